//! The acting loop's sink for the distributed mode: each environment copy's trajectory is a
//! loaned shared-memory sample, filled step by step and sent when it is cut.

use super::{LoanedTrajectory, SendError, TrajectoryPublisher};
use crate::acting::{TrajectoryBuffer, TrajectorySink};
use crate::trajectory::{StepRecord, TrajectoryMeta};

impl TrajectoryBuffer for LoanedTrajectory {
    type Error = SendError;
    fn set_goal_view(&mut self, view: &[u8], hash: u64) -> Result<(), SendError> {
        LoanedTrajectory::set_goal_view(self, view, Some(hash))
    }
    fn push_state_view(&mut self, view: &[u8], hash: u64) -> Result<(), SendError> {
        LoanedTrajectory::push_state_view(self, view, Some(hash))
    }
    fn push_step(&mut self, step: StepRecord) -> Result<(), SendError> {
        LoanedTrajectory::push_step(self, step)
    }
}

/// Sends through a [`TrajectoryPublisher`] without waking the learner; the caller wakes it with
/// [`IpcSink::notify`]. An actor whose learner waits for its whole share of a version wakes it
/// once, when the share is sent, instead of once per trajectory (each wake-up preempts the
/// idle-priority actor mid-step). Counts what reached no learner.
pub struct IpcSink<'a> {
    pub publisher: &'a TrajectoryPublisher,
    pub sent: u64,
    /// Sent while no learner was subscribed (lost).
    pub unheard: u64,
    /// Sent since the last wake-up.
    unnotified: u64,
}

impl<'a> IpcSink<'a> {
    pub fn new(publisher: &'a TrajectoryPublisher) -> Self {
        IpcSink { publisher, sent: 0, unheard: 0, unnotified: 0 }
    }

    /// Wakes the learner if anything was sent since the last wake-up.
    pub fn notify(&mut self) -> Result<(), SendError> {
        if self.unnotified > 0 {
            self.publisher.notify()?;
            self.unnotified = 0;
        }
        Ok(())
    }
}

impl TrajectorySink for IpcSink<'_> {
    type Error = SendError;
    type Buffer = LoanedTrajectory;
    fn begin(&mut self) -> Result<LoanedTrajectory, SendError> {
        self.publisher.loan()
    }
    fn finish(&mut self, buffer: LoanedTrajectory, meta: TrajectoryMeta) -> Result<(), SendError> {
        tracing::debug!(actor = meta.actor_id, seq = meta.seq, version = meta.policy_version, steps = buffer.len(), "sending trajectory");
        let delivered = buffer.send_quiet(meta)?;
        self.sent += 1;
        self.unnotified += 1;
        if delivered == 0 {
            self.unheard += 1;
        }
        Ok(())
    }
}
