//! `LoadCalibration` over three ticks. Built in one tick, a calibration cost a Cortex-M4F (f64
//! in software) more than the 84,000 instructions of half a 1 ms tick at 168 MHz: checking
//! the parameters about 14,000, the model (compliance matrix and its Cholesky factor) about
//! 21,000 more, the allocator about 30,000, the frame's own decoding about 17,000.
//!
//! - The tick it arrives, everything cheap that can refuse it is checked: the state, the
//!   checksum, the parameters ([`WireCalibration::to_params`]) and the compensator. A refusal
//!   is answered at once and changes nothing.
//! - The next tick builds its model, which refuses a singular compliance.
//! - The tick after builds its allocator, the control step and the motor zeros from the taut
//!   positions, puts the calibration in force and only then answers (`Ack`, or the `Nack`
//!   with its reason, the calibration in force unchanged).
//!
//! Until then the previous calibration stays in force; a frame that arrives meanwhile
//! (a retransmission of the load, the next command) first completes the load, so commands
//! apply in order and the answer never precedes the load.

use zeroslack_core::Allocator;
use zeroslack_core::compensate::AnyCompensator;
use zeroslack_core::control::ControlStep;
use zeroslack_core::model::Model;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{
    BoardState as S, DriveMode, EventKind, NackReason, WireCalibration,
};

use crate::Firmware;

/// A calibration checked on arrival, waiting for its model and allocator.
#[derive(Debug, Clone)]
pub(crate) struct StagedCalibration<const N: usize> {
    /// Sequence number of the `LoadCalibration` frame, answered once the load completes.
    seq: u16,
    checksum: u32,
    params: CatheterParams<N>,
    /// Built the tick after arrival.
    model: Option<Model<N>>,
}

impl<const N: usize> Firmware<N> {
    /// `LoadCalibration` (frame `seq`), only while straight: a new calibration moves the
    /// motors for the same bend. The calibration already loaded (same checksum) changes
    /// nothing, so it is accepted while holding a bend too: a host that left the catheter
    /// bent does not make the next one straighten, release and pretension it again to load
    /// what it has. `Ok(true)`: staged, answered when [`Self::step_calibration_load`]
    /// completes it.
    pub(crate) fn load_calibration(
        &mut self,
        seq: u16,
        cal: &WireCalibration,
        checksum: u32,
    ) -> Result<bool, NackReason> {
        let intact = cal.verify(checksum);
        let loaded = intact && checksum == self.cal_checksum;
        self.may_load_calibration(loaded)?;
        if !intact {
            return Err(NackReason::BadChecksum);
        }
        if loaded {
            self.event(EventKind::CalibrationLoaded { checksum });
            return Ok(false);
        }
        let params = cal
            .to_params::<N>()
            .map_err(|_| NackReason::BadCalibration)?;
        for h in &params.hysteresis {
            AnyCompensator::for_axis(&self.board.compensator, h)
                .map_err(|_| NackReason::BadCalibration)?;
        }
        self.staged_calibration = Some(StagedCalibration {
            seq,
            checksum,
            params,
            model: None,
        });
        Ok(true)
    }

    /// Whether the present state lets a calibration load (`loaded`: the one in force).
    fn may_load_calibration(&self, loaded: bool) -> Result<(), NackReason> {
        match self.state {
            S::Idle | S::Ready | S::Stopped | S::Boot | S::Released => Ok(()),
            S::Holding if loaded || self.is_straight() => Ok(()),
            S::Fault => Err(NackReason::Faulted),
            _ => Err(NackReason::WrongState),
        }
    }

    /// Whether a calibration load waits for its next step.
    pub(crate) fn calibration_staged(&self) -> bool {
        self.staged_calibration.is_some()
    }

    /// This tick's step of a staged load: the model, else the rest and the answer.
    pub(crate) fn step_calibration_load(&mut self) {
        let Some(mut staged) = self.staged_calibration.take() else {
            return;
        };
        match staged.model {
            None => match Model::new(staged.params) {
                Ok(model) => {
                    staged.model = Some(model);
                    self.staged_calibration = Some(staged);
                }
                Err(_) => self.answer_staged(staged.seq, Err(NackReason::BadCalibration)),
            },
            Some(model) => {
                let outcome = self.commit_calibration(model, staged.checksum);
                self.answer_staged(staged.seq, outcome);
            }
        }
    }

    /// Completes a staged load now, whatever it costs this tick.
    pub(crate) fn finish_calibration_load(&mut self) {
        while self.calibration_staged() {
            self.step_calibration_load();
        }
    }

    /// Builds the allocator, the control step and the motor zeros for `model`'s calibration
    /// and puts it in force; `Err` leaves the one in force.
    fn commit_calibration(&mut self, model: Model<N>, checksum: u32) -> Result<(), NackReason> {
        // Nothing moves while staged but a fault may have latched.
        self.may_load_calibration(false)?;
        let params = *model.params();
        let allocator = Allocator::new(&params).map_err(|_| NackReason::BadCalibration)?;
        let control = ControlStep::from_parts(model, allocator, &self.board.compensator)
            .map_err(|_| NackReason::BadCalibration)?;
        let offsets = match (self.board.drive, self.engagement.taut) {
            (DriveMode::ZeroSlack, Some(taut)) => Some(
                Self::offsets_from_taut(&control, &taut, self.engagement.taut_tmin)
                    .ok_or(NackReason::BadCalibration)?,
            ),
            _ => self.engagement.offsets,
        };
        self.cal = params;
        self.cal_checksum = checksum;
        self.control = control;
        self.engagement.offsets = offsets;
        self.event(EventKind::CalibrationLoaded { checksum });
        Ok(())
    }

    /// Records and sends the answer to the staged load's frame `seq`.
    fn answer_staged(&mut self, seq: u16, outcome: Result<(), NackReason>) {
        let answer = self.comms.complete(seq, outcome);
        self.send(&answer);
    }
}
