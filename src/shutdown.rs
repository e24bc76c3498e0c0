//! The stop signals of the long-running programs: every catchable signal that asks a
//! process to end. SIGTERM (`systemctl stop`, `kill`), SIGINT (Ctrl-C), SIGHUP (the
//! terminal or the ssh session closed) and SIGQUIT (Ctrl-\) all mean the same: a closed
//! terminal must not drop the payload, so none of them is left to its default action
//! (which ends the process at once, motors holding their last command). SIGKILL and
//! SIGSTOP cannot be caught.

use tokio::signal::unix::{Signal, SignalKind, signal as unix_signal};

/// The signals [`signal`] and [`stop_requests`] take, with their names.
const STOP_SIGNALS: [(&str, SignalKind); 4] = [
    ("SIGTERM", SignalKind::terminate()),
    ("SIGINT", SignalKind::interrupt()),
    ("SIGHUP", SignalKind::hangup()),
    ("SIGQUIT", SignalKind::quit()),
];

/// A handler for every one of [`STOP_SIGNALS`], installed when this returns.
fn install() -> Vec<(&'static str, Signal)> {
    STOP_SIGNALS
        .iter()
        .map(|&(name, kind)| {
            let s =
                unix_signal(kind).unwrap_or_else(|e| panic!("installing the {name} handler: {e}"));
            (name, s)
        })
        .collect()
}

/// The name of the next signal to arrive on any of `handlers`.
async fn next(handlers: &mut [(&'static str, Signal)]) -> &'static str {
    std::future::poll_fn(|cx| {
        for (name, s) in handlers.iter_mut() {
            if s.poll_recv(cx).is_ready() {
                return std::task::Poll::Ready(*name);
            }
        }
        std::task::Poll::Pending
    })
    .await
}

/// Resolves on the first stop signal (`sitl`: end the run). The handlers are installed
/// when the future is first polled.
pub async fn signal() {
    let mut handlers = install();
    let name = next(&mut handlers).await;
    tracing::info!("{name}: stopping");
}

/// `fly`'s stop requests (docs/safety.md): the first stop signal asks the daemon to land
/// (`StopRequest::Land`: if flying, the controlled descent, then stop), every later one
/// to stop now (`StopRequest::Now`: motors cut at once). Must be called inside the
/// runtime; the handlers are installed before it returns.
pub fn stop_requests() -> tokio::sync::mpsc::UnboundedReceiver<daemon::StopRequest> {
    let mut handlers = install();
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    tokio::spawn(async move {
        let mut request = daemon::StopRequest::Land;
        loop {
            let name = next(&mut handlers).await;
            tracing::warn!("{name}: stop requested ({request:?})");
            if tx.send(request).is_err() {
                return;
            }
            request = daemon::StopRequest::Now;
        }
    });
    rx
}
