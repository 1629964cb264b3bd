//! The in-process simulator as a transport: the real byte protocol over an in-memory pipe,
//! one board tick per poll, as fast as the machine allows.

use std::io;
use std::path::Path;

use firmware_sim::plant::FrontConfig;
use firmware_sim::sim::Simulator;
use zeroslack_core::protocol::TrackerSample;

use super::transport::Transport;

/// A simulator owned by the host.
#[derive(Debug)]
pub struct InProcess {
    sim: Simulator,
}

impl InProcess {
    /// Wraps `sim`.
    pub fn new(sim: Simulator) -> Self {
        Self { sim }
    }

    /// The simulator (for tests and the plant's truth).
    pub fn sim(&self) -> &Simulator {
        &self.sim
    }

    /// The simulator, mutably (for tests that inject sensor faults).
    pub fn sim_mut(&mut self) -> &mut Simulator {
        &mut self.sim
    }

    /// The bench operation between patients: detaches the attached catheter (its rods
    /// retracted, as after `Release`); the id it had. The error says why the fan lock refused.
    pub fn detach_catheter(&mut self) -> Result<Option<u32>, String> {
        self.sim
            .detach_catheter()
            .map(|front| front.id())
            .map_err(|e| format!("detach refused: {e}"))
    }

    /// Attaches the catheter of the catheter file `path` (none attached, every rod
    /// retracted); its id. The error names the file, or says why the fan lock refused.
    pub fn attach_catheter_file(&mut self, path: &Path) -> Result<Option<u32>, String> {
        let front = FrontConfig::load(path).map_err(|e| e.to_string())?;
        self.sim
            .attach_catheter(&front)
            .map_err(|e| format!("attach {} refused: {e}", path.display()))?;
        Ok(front.id())
    }
}

impl Transport for InProcess {
    fn clock_is_the_boards(&self) -> bool {
        true
    }
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.sim.host_write(bytes);
        Ok(())
    }

    fn poll(&mut self, out: &mut Vec<u8>) -> io::Result<()> {
        self.sim.tick().map_err(io::Error::other)?;
        self.sim.host_read(out);
        Ok(())
    }

    fn now_us(&self) -> u64 {
        u64::from(self.sim.board_tick()) * 1_000_000 / u64::from(self.sim.tick_hz().max(1))
    }

    fn tracker(&mut self) -> io::Result<Vec<TrackerSample>> {
        Ok(self.sim.tracker_samples())
    }

    fn describe(&self) -> String {
        "in-process simulator".to_owned()
    }
}
