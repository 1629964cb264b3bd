//! The board's motors on the simulated plant: the firmware's [`Motors`] implemented on the
//! plant's four drivers (commands to their position loops, readings of their encoders and
//! force estimates). The plant itself knows nothing of the firmware; this is the wiring
//! between them.

use zeroslack_firmware::hal::{Connector, Motors};

use crate::plant::{Plant, TENDONS};

impl Motors<TENDONS> for Plant {
    fn set_enabled(&mut self, enabled: bool) {
        self.set_enabled_all(enabled);
    }
    fn set_positions(&mut self, setpoints: &[f64; TENDONS]) {
        self.set_setpoints(setpoints);
    }
    fn positions(&self) -> [f64; TENDONS] {
        self.encoder_positions()
    }
    fn forces(&self) -> [f64; TENDONS] {
        self.force_readings()
    }
    fn connector(&self) -> Connector {
        Connector {
            attached: self.attached(),
            id: self.catheter_id(),
        }
    }
}

/// The firmware's view of a plant: four motor drivers, nothing else.
#[derive(Debug)]
pub struct MotorPort<'a> {
    plant: &'a mut Plant,
}

impl Plant {
    /// A borrowed handle through which firmware drives the motors and nothing else.
    pub fn motor_port(&mut self) -> MotorPort<'_> {
        MotorPort { plant: self }
    }
}

impl Motors<TENDONS> for MotorPort<'_> {
    fn set_enabled(&mut self, enabled: bool) {
        Motors::set_enabled(self.plant, enabled);
    }
    fn set_positions(&mut self, setpoints: &[f64; TENDONS]) {
        Motors::set_positions(self.plant, setpoints);
    }
    fn positions(&self) -> [f64; TENDONS] {
        Motors::positions(self.plant)
    }
    fn forces(&self) -> [f64; TENDONS] {
        Motors::forces(self.plant)
    }
    fn connector(&self) -> Connector {
        Motors::connector(self.plant)
    }
}
