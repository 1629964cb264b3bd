//! The firmware's fixed settings (what a real board keeps in flash), separate from the
//! run-time [`BoardConfig`] the host sends.

use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::protocol::{BoardConfig, DriveMode};

/// Firmware constants. Units in the names; every default says where it comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirmwareConfig {
    /// Control rate (Hz). Default 1 kHz (issue 3).
    pub tick_hz: u32,
    /// Rod speed while searching for magnetic contact (m/s). Default 20 mm/s.
    pub engage_speed_m_per_s: f64,
    /// Travel past the start without contact after which engaging fails (m). Default 15 mm.
    pub engage_travel_m: f64,
    /// Force dip (N, pulling toward the anchor) that marks the magnets' snap-in. Default
    /// 0.25 N: well above the force estimate's noise, below the attraction at contact.
    pub contact_dip_n: f64,
    /// Largest rod speed while pretensioning (m/s). Default 5 mm/s.
    pub pretension_speed_m_per_s: f64,
    /// Pretension force loop gain (m/s per N of tension error). Default 2 mm/s per N.
    pub pretension_gain_m_per_s_per_n: f64,
    /// Relative tension band around `tmin` that counts as taut. Default 10 %.
    pub pretension_tolerance: f64,
    /// Consecutive ticks within the band that prove a tendon taut. Default 200 ms.
    pub pretension_settle_ticks: u32,
    /// Ticks after which pretensioning fails. Default 10 s.
    pub pretension_timeout_ticks: u32,
    /// Largest allowed |position - setpoint| (m) ... Default 2 mm.
    pub following_error_m: f64,
    /// ... for this many consecutive ticks before it faults. Default 50 ms.
    pub following_error_ticks: u32,
    /// Ticks a guard's violation must last before it faults (filters sensor noise).
    /// Default 5 ms.
    pub guard_ticks: u32,
    /// Ticks the spool-side tension must stay below `tmin / 2` at rest, beyond the tension
    /// floor's whole travel at its rate (`floor_travel_m / floor_speed_m_per_s`, 1.5 s),
    /// before it faults. Default 500 ms: longer than the creep of the sheath friction after
    /// a move. A slack tendon is so caught 2 s after it reads low.
    pub tension_low_ticks: u32,
    /// Duration of the ramp of `Stop` back to the straight, `tmin` pose (s). Default 1 s.
    pub stop_ramp_s: f64,
    /// Most motor travel (m) the tension floor may add to one tendon at rest (see the
    /// `floor` module). Default 3 mm (1 mm along the tendon): sized from the sheath's
    /// friction on the default plant, where a hold in mid-motion (a host lost at the
    /// sinusoid's peak rate) leaves up to 1.9 mm of motor travel slack on the spool side of
    /// the tendon being paid out, held by the sticking sheath (`tests/tests/end_state.rs`
    /// prints it); bounded so that a tendon that really is slack, detached or broken still
    /// reads low after the floor's travel and trips the `tmin / 2` guard.
    pub floor_travel_m: f64,
    /// Tension-floor gain (m/s of motor travel per N of spool-side tension below `tmin`).
    /// Default 4 mm/s per N.
    pub floor_gain_m_per_s_per_n: f64,
    /// Largest rate of the tension floor (m/s), pulling in at rest or bleeding off in motion.
    /// Default 2 mm/s: its whole travel in 1.5 s.
    pub floor_speed_m_per_s: f64,
    /// Largest tension difference (N) the sheath's friction may hold between a tendon's
    /// spool side and the rest of it, the catheter's friction range: the bound of the
    /// tension-floor plausibility guard (see `guards`). Default 5 N: the default plant's
    /// sheath holds the spool side of a tendon paid out at the sinusoid's peak rate slack by
    /// up to 1.92 mm of motor travel, 4.03 N of stretch of a 1 m, 6.3 kN tendon at 3:1,
    /// plus 1 N of margin for the force estimate and the shaft's compliance.
    pub sheath_friction_max_n: f64,
    /// Run-time configuration at boot.
    pub boot_config: BoardConfig,
}

impl Default for FirmwareConfig {
    fn default() -> Self {
        Self {
            tick_hz: 1000,
            engage_speed_m_per_s: 0.02,
            engage_travel_m: 0.015,
            contact_dip_n: 0.25,
            pretension_speed_m_per_s: 0.005,
            pretension_gain_m_per_s_per_n: 0.002,
            pretension_tolerance: 0.1,
            pretension_settle_ticks: 200,
            pretension_timeout_ticks: 10_000,
            following_error_m: 0.002,
            following_error_ticks: 50,
            guard_ticks: 5,
            tension_low_ticks: 500,
            stop_ramp_s: 1.0,
            floor_travel_m: 0.003,
            floor_gain_m_per_s_per_n: 0.004,
            floor_speed_m_per_s: 0.002,
            sheath_friction_max_n: 5.0,
            boot_config: BoardConfig {
                compensator: CompensatorConfig::None,
                telemetry_every_ticks: 1,
                watchdog_ms: 100,
                drive: DriveMode::ZeroSlack,
                telemetry_fields: zeroslack_core::protocol::TelemetryFields::ALL,
            },
        }
    }
}
