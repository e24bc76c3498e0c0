//! The fan-out of a tick: the hosted robots' tasks and the actuator writer, started
//! together and ended together. Each robot task owns exactly one `RobotController` and
//! shares no mutable state; the writer is woken once per tick, by the last robot's answer
//! ([`Answers`]).
//!
//! They run on the caller's runtime: the daemon's is the flight thread's current-thread
//! runtime, beside the core that sends the snapshots ([`crate::flight_thread`]).
//! `cargo bench -p daemon --bench fanout` compares that with the fan-out on a 2-worker
//! multi-thread runtime and on a current-thread runtime of its own thread, fed from another
//! (docs/performance.md, "Fan-out").

use std::sync::Arc;

use tokio::sync::{broadcast, mpsc, oneshot};
use tokio::task::JoinHandle;

use crate::robot::{Answers, RobotCmd, Snapshot, robot_task};
use crate::startup::HostedRobot;
use crate::writer::{Writer, WriterRobot};

/// One hosted robot's task inputs.
pub(crate) struct RobotTask {
    pub id: u32,
    pub controller: control::RobotController,
    pub cmds: mpsc::UnboundedReceiver<RobotCmd>,
}

/// The hosted robots, split for the fan-out: the shell's command sender of each robot, the
/// robot tasks' inputs and the writer's channel map, all in hosting order.
pub(crate) struct Hosting {
    pub cmds: Vec<mpsc::UnboundedSender<RobotCmd>>,
    pub tasks: Vec<RobotTask>,
    pub writer: Vec<WriterRobot>,
}

impl Hosting {
    pub fn new(hosted: &[HostedRobot]) -> Self {
        let mut h = Self {
            cmds: Vec::new(),
            tasks: Vec::new(),
            writer: Vec::new(),
        };
        for r in hosted {
            let (tx, rx) = mpsc::unbounded_channel();
            h.cmds.push(tx);
            h.tasks.push(RobotTask {
                id: r.id,
                controller: r.controller,
                cmds: rx,
            });
            h.writer.push(WriterRobot {
                id: r.id,
                channel: r.channel,
                curve: r.curve,
            });
        }
        h
    }
}

/// The running fan-out.
pub(crate) struct FanOut {
    writer_done: Option<oneshot::Receiver<()>>,
    task: JoinHandle<()>,
}

impl FanOut {
    /// Start the robot tasks and the writer on the current runtime, each subscribed to
    /// `snapshots`; they end after the last snapshot (or when its sender is dropped).
    pub fn start(
        robots: Vec<RobotTask>,
        writer: Writer,
        snapshots: &broadcast::Sender<Arc<Snapshot>>,
    ) -> Self {
        let (results_tx, results_rx) = mpsc::channel(robots.len().max(1) * 8);
        let answers = Arc::new(Answers::new(robots.len()));
        let (writer_tx, writer_done) = oneshot::channel();
        let tasks: Vec<_> = robots
            .into_iter()
            .enumerate()
            .map(|(k, r)| {
                tokio::spawn(robot_task(
                    k,
                    r.id,
                    r.controller,
                    snapshots.subscribe(),
                    r.cmds,
                    results_tx.clone(),
                    answers.clone(),
                ))
            })
            .collect();
        drop(results_tx);
        let writer_snapshots = snapshots.subscribe();
        let task = tokio::spawn(async move {
            writer.run(writer_snapshots, results_rx, &answers).await;
            let _ = writer_tx.send(());
            for t in tasks {
                if let Err(e) = t.await {
                    tracing::error!("robot task: {e}");
                }
            }
        });
        Self {
            writer_done: Some(writer_done),
            task,
        }
    }

    /// Wait until the writer has sent its last (zero, disarmed) motor message.
    pub async fn writer_done(&mut self) {
        if let Some(rx) = self.writer_done.take()
            && rx.await.is_err()
        {
            tracing::error!("the actuator writer ended without its last motor message");
        }
    }

    /// Wait until every robot task has ended too.
    pub async fn join(self) {
        if let Err(e) = self.task.await {
            tracing::error!("writer task: {e}");
        }
    }
}
