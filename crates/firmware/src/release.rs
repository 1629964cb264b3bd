//! Letting go of the catheter: `Release` retracts every rod to the retracted end of its
//! stroke, clear of its tendon anchor, and forgets what engaging and pretensioning found, so
//! that another catheter can be attached and engaged.
//!
//! Each rod's setpoint falls from where the rod is to 0 at `engage_speed_m_per_s` (the speed
//! the rods approach the anchors with); the tendon's tension falls with it to zero within the
//! first millimetre or so, and the rod leaves its anchor in the fan lock at the retracted end.

use zeroslack_core::protocol::{BoardState as S, NackReason};

use crate::{Engagement, Firmware};

/// A rod counts as back at the retracted end within this distance of 0 (m): a few encoder
/// counts, far inside the contact gap.
const RETRACTED_M: f64 = 50e-6;

impl<const N: usize> Firmware<N> {
    /// `Release`: only with the catheter straight and at rest; refused `WrongState` (nothing
    /// moves) while it is bent, moving, engaging or faulted.
    pub(crate) fn release(&mut self) -> Result<(), NackReason> {
        match self.state {
            S::Idle | S::Ready | S::Stopped | S::Boot => {}
            S::Holding if self.is_straight() => {}
            S::Releasing | S::Released => return Ok(()),
            _ => return Err(NackReason::WrongState),
        }
        self.hold_here();
        self.forget_catheter();
        self.transition(S::Releasing);
        Ok(())
    }

    /// Forgets the engaged catheter: contacts, taut positions, every motor's zero, the queue
    /// and the compensator's memory.
    fn forget_catheter(&mut self) {
        self.engagement = Engagement {
            offsets: None,
            taut: None,
            taut_tmin: 0.0,
        };
        self.desired = [0.0; 2];
        self.commanded = [0.0; 2];
        self.queue.clear(self.now, self.desired);
        self.end_of_stream = false;
        self.control.reset();
    }

    /// Releasing: every setpoint moves toward 0 by `engage_speed_m_per_s` per second; once
    /// every rod is back, released.
    pub(crate) fn release_step(&mut self) {
        let step = self.cfg.engage_speed_m_per_s * self.dt();
        for t in &mut self.tendons {
            t.setpoint = (t.setpoint - step).max(0.0);
        }
        let back = self
            .tendons
            .iter()
            .all(|t| t.setpoint <= 0.0 && t.pos <= RETRACTED_M);
        if back {
            self.transition(S::Released);
        }
    }
}
