//! Moving between states: the per-tick dispatch to what the present state runs, transitions
//! (each announced to the host), the fault latch and the holds.

use zeroslack_core::protocol::{BoardState, EventKind, FaultKind};

use crate::Firmware;

impl<const N: usize> Firmware<N> {
    /// Runs this tick's step of the present state's procedure, if it has one.
    pub(crate) fn advance(&mut self) {
        use BoardState as S;
        match self.state {
            S::Engaging => self.engage_step(),
            S::Pretensioning => self.pretension_step(),
            S::Tracking => self.track_step(),
            S::Stopping => self.stop_step(),
            S::Releasing => self.release_step(),
            S::Boot | S::Idle | S::Ready | S::Holding | S::Stopped | S::Fault | S::Released => {}
        }
    }

    /// Commands every motor to stay where it is; a motor whose encoder reads NaN or
    /// infinity keeps its previous setpoint (never a non-finite setpoint to a driver).
    pub(crate) fn hold_here(&mut self) {
        for t in &mut self.tendons {
            if t.pos.is_finite() {
                t.setpoint = t.pos;
            }
            // The positions already hold whatever the tension floor pulled in.
            t.floor = 0.0;
        }
    }

    pub(crate) fn transition(&mut self, to: BoardState) {
        if to != self.state {
            let from = self.state;
            self.state = to;
            self.event(EventKind::StateChanged { from, to });
        }
    }

    /// Latches `kind`: every motor holds where it is, the queue is dropped, state fault.
    pub(crate) fn latch(&mut self, kind: FaultKind) {
        if self.state == BoardState::Fault {
            return;
        }
        self.fault = Some(kind);
        self.hold_here();
        self.queue.clear(self.now, self.desired);
        self.event(EventKind::Fault(kind));
        self.transition(BoardState::Fault);
    }

    /// Drops the queue and holds the present target.
    pub(crate) fn hold(&mut self) {
        self.queue.clear(self.now, self.desired);
        self.end_of_stream = false;
        self.transition(BoardState::Holding);
    }
}
