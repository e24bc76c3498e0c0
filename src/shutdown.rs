//! The stop signals of the long-running programs: Ctrl-C (SIGINT) or SIGTERM.

use tokio::signal::unix::{SignalKind, signal as unix_signal};

/// Resolves on the first SIGINT or SIGTERM (`sitl`: end the run).
pub async fn signal() {
    let mut term = unix_signal(SignalKind::terminate()).expect("installing the SIGTERM handler");
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}

/// `fly`'s stop requests (docs/safety.md): the first SIGINT or SIGTERM asks the daemon to
/// land (`StopRequest::Land`: if flying, the controlled descent, then stop), every later
/// one to stop now (`StopRequest::Now`: motors cut at once). Must be called inside the
/// runtime; the handlers are installed before it returns.
pub fn stop_requests() -> tokio::sync::mpsc::UnboundedReceiver<daemon::StopRequest> {
    let mut term = unix_signal(SignalKind::terminate()).expect("installing the SIGTERM handler");
    let mut int = unix_signal(SignalKind::interrupt()).expect("installing the SIGINT handler");
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    tokio::spawn(async move {
        let mut request = daemon::StopRequest::Land;
        loop {
            let name = tokio::select! {
                _ = term.recv() => "SIGTERM",
                _ = int.recv() => "SIGINT",
            };
            tracing::warn!("{name}: stop requested ({request:?})");
            if tx.send(request).is_err() {
                return;
            }
            request = daemon::StopRequest::Now;
        }
    });
    rx
}
