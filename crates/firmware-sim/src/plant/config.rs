//! The plant file: every physical value of the simulated world, in TOML.
//!
//! Keys carry their unit in their name (`stroke_mm`, `force_peak_n`, `kb_nm2`); the plant
//! converts them to SI when it is built. Every section and key may be omitted (it then takes
//! its default), unknown keys are refused, and every value is checked (finite, positive where
//! it must be, within range) with a message that names the key: for example
//! `plant.toml: motors.force_peak_n must be > 0`.
//!
//! [`default_toml`] is the default file with comments; values not taken from a datasheet, the
//! paper or DESIGN.md are marked `# estimate` there.

use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

use super::routing::{MAX_CURVATURE_PER_M, MAX_PIECES, MAX_ROUTINGS, Piece, Routing};

/// Number of tendons (and motors) of the simulated robot.
pub const TENDONS: usize = 4;

/// Least plant substep rate (Hz) the simulator accepts.
pub const MIN_SUBSTEP_HZ: f64 = 10_000.0;

/// Largest plant substep rate (Hz): a simulated second then costs a million substeps.
pub const MAX_SUBSTEP_HZ: f64 = 1_000_000.0;

/// Largest tracker rate (Hz).
pub const MAX_TRACKER_HZ: f64 = 1_000.0;

/// Largest number of friction elements (nodes) per tendon.
pub const MAX_FRICTION_NODES: u32 = 64;

/// Each tendon's list in the file: exactly [`TENDONS`] values, never cut or padded (toml
/// names the key and the line of a list of another length).
fn per_tendon<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; TENDONS], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    let n = v.len();
    <[f64; TENDONS]>::try_from(v)
        .map_err(|_| serde::de::Error::invalid_length(n, &"4 values, one per tendon"))
}

/// Why a plant file was refused.
#[derive(Debug, thiserror::Error)]
pub enum PlantConfigError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// File name as given.
        file: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The text is not valid TOML, has an unknown key or a value of the wrong type. The
    /// message is toml's, with the line, the column and the key.
    #[error("{file}: {message}")]
    Parse {
        /// File name as given.
        file: String,
        /// toml's message (names the key, with a span).
        message: String,
    },
    /// A value parsed but is physically invalid.
    #[error("{file}: {error}")]
    Invalid {
        /// File name as given.
        file: String,
        /// Which key and why.
        error: InvalidValue,
    },
}

/// A value outside its valid range: the dotted key (with an index for list entries) and the
/// rule it breaks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key} {rule}")]
pub struct InvalidValue {
    /// Dotted key, e.g. `motors.force_peak_n` or `tendons.slack_mm[2]`.
    pub key: String,
    /// The rule, e.g. `must be > 0`.
    pub rule: String,
}

/// Simulation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Plant substep rate (Hz), 10 kHz ..= 1 MHz. Rods and drivers advance every substep.
    pub substep_hz: f64,
    /// The quasi-static parts (tendon friction nodes and the bending section's moment
    /// balance) are solved together every this many substeps (1 ..= 50), over the time since the last
    /// solve; the rods in between feel the proximal segment's tension from their own fresh
    /// position and the latest node positions.
    pub quasi_static_every: u32,
}

/// The four linear motors (Faulhaber LM 1483-080-11-C) with their drivers' position loops,
/// and the magnetic coupling of each rod to its tendon anchor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorConfig {
    /// Stroke (mm): positions run from 0 (retracted) to this.
    pub stroke_mm: f64,
    /// Moving mass of the rod with its magnet (g).
    pub rod_mass_g: f64,
    /// Continuous force (N): the thermal (I^2 t) limit.
    pub force_continuous_n: f64,
    /// Peak force (N): the driver's current limit.
    pub force_peak_n: f64,
    /// Thermal time constant of the I^2 t limiter (s).
    pub thermal_time_constant_s: f64,
    /// Speed limit of the driver's profile (m/s).
    pub speed_max_m_per_s: f64,
    /// Acceleration limit of the driver's profile (m/s^2).
    pub accel_max_m_per_s2: f64,
    /// Position-loop gain (1/s): velocity command per metre of position error.
    pub position_gain_per_s: f64,
    /// Velocity-loop (PI) bandwidth (Hz).
    pub velocity_bandwidth_hz: f64,
    /// Viscous friction of the rod's guide (N*s/m).
    pub viscous_damping_n_s_per_m: f64,
    /// Encoder resolution (um): reported positions are multiples of it.
    pub encoder_resolution_um: f64,
    /// Standard deviation of the force estimate's noise (N).
    pub force_noise_n: f64,
    /// Seed of the force-noise generator.
    pub noise_seed: u64,
    /// Distance (mm) from the retracted rod to magnetic contact with its tendon anchor, per
    /// motor.
    #[serde(deserialize_with = "per_tendon")]
    pub contact_gap_mm: [f64; TENDONS],
    /// Magnetic attraction (N) between rod and anchor just before contact.
    pub magnet_force_n: f64,
    /// Decay length (mm) of the attraction: `F = magnet_force_n * exp(-gap / range)`.
    pub magnet_range_mm: f64,
}

/// The 3:1 spools between motor rods and tendons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpoolConfig {
    /// Motor displacement per tendon displacement; tendon tension per motor force.
    pub ratio: f64,
}

/// The tendons: elastic, slack when not pulled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TendonConfig {
    /// Unstretched length of each tendon from spool to tip (m): the handle's free length,
    /// the shaft's sheath and the bending section.
    #[serde(deserialize_with = "per_tendon")]
    pub length_m: [f64; TENDONS],
    /// Axial stiffness `E A` of each tendon (N): stretch = tension * length / EA.
    #[serde(deserialize_with = "per_tendon")]
    pub axial_stiffness_n: [f64; TENDONS],
    /// Slack (mm of tendon) when the rod makes magnetic contact: the tendon pays out this much
    /// before it carries tension.
    #[serde(deserialize_with = "per_tendon")]
    pub slack_mm: [f64; TENDONS],
    /// Friction elements per tendon along its sheath (1 ..= 64), each a node in its middle;
    /// the tendon is `friction_nodes + 1` elastic segments between them.
    pub friction_nodes: u32,
}

/// Friction of each tendon in its sheath through the proximal shaft: Coulomb friction with
/// the capstan law's normal load (tension times the shaft's curvature, from
/// [`ShaftConfig::routing`]), a tension-independent part and a small viscous part. See
/// [`super::tendon`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SheathConfig {
    /// Friction coefficient of tendon on sheath, per tendon.
    #[serde(deserialize_with = "per_tendon")]
    pub friction_coefficient: [f64; TENDONS],
    /// Tension-independent friction summed along the sheath, per tendon (N).
    #[serde(deserialize_with = "per_tendon")]
    pub coulomb_n: [f64; TENDONS],
    /// Viscous drag of the lubricated tendon-sheath contact, summed along the sheath, per
    /// tendon (N*s/m): a sliding element feels `viscous_n_s_per_m / friction_nodes` times its
    /// speed on top of its Coulomb capacity.
    #[serde(deserialize_with = "per_tendon")]
    pub viscous_n_s_per_m: [f64; TENDONS],
}

/// The catheter's proximal shaft from the handle to the bending section: its length, its
/// axial stiffness, where the tendons run in it, and its routing (curvature along its length,
/// on a schedule). See [`super::routing`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShaftConfig {
    /// Length of the shaft, the tendons' sheaths (mm).
    pub length_mm: f64,
    /// Axial stiffness `E A` of the shaft (N): it shortens by the tendons' total tension
    /// times its length over this.
    pub axial_stiffness_n: f64,
    /// x offset of each tendon from the shaft's axis (mm).
    #[serde(deserialize_with = "per_tendon")]
    pub offset_x_mm: [f64; TENDONS],
    /// y offset of each tendon from the shaft's axis (mm).
    #[serde(deserialize_with = "per_tendon")]
    pub offset_y_mm: [f64; TENDONS],
    /// Routings in time order, the first from time 0 (none: a straight shaft).
    pub routing: Vec<Routing>,
}

/// Slow drifts of friction and bending stiffness with time and use (see [`super::drift`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriftConfig {
    /// Relative RMS of each tendon's friction drift (0 ..= 0.2).
    pub friction_rms: f64,
    /// Relative RMS of the bending stiffness's drift (0 ..= 0.2).
    pub stiffness_rms: f64,
    /// Time constant of the drifts (s, 1 ..= 1e6).
    pub time_constant_s: f64,
    /// Relative growth of friction per metre of tendon travel at the spool (1/m, 0 ..= 1).
    pub friction_wear_per_m: f64,
    /// Seed of the drifts.
    pub seed: u64,
}

/// The bending section: its true length and stiffnesses, tendon layout, the friction of the
/// tendons in its lumens, its weight and the orientation of its base in the room. See
/// [`super::catheter`] for the statics these values enter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CatheterConfig {
    /// Length of the bending section `L` (mm).
    pub length_mm: f64,
    /// Bending stiffness `[Kb_x, Kb_y]` (N*m^2) at small curvature.
    pub kb_nm2: [f64; 2],
    /// Torsional stiffness `GJ` (N*m^2) (the Cosserat reference's; the per-step model has no
    /// torsion).
    pub torsional_stiffness_nm2: f64,
    /// Axial stiffness `EA` of the section (N): the tendons' load shortens it by
    /// `sum T * length / EA`.
    pub axial_stiffness_n: f64,
    /// x offset of each tendon from the central axis (mm).
    #[serde(deserialize_with = "per_tendon")]
    pub offset_x_mm: [f64; TENDONS],
    /// y offset of each tendon from the central axis (mm).
    #[serde(deserialize_with = "per_tendon")]
    pub offset_y_mm: [f64; TENDONS],
    /// Stiffening with curvature: the moment is `Kb u (1 + s (L |u|)^2)` at local curvature
    /// `u` (1/rad^2).
    pub stiffening_per_rad2: f64,
    /// Friction coefficient of each tendon in its lumen along the section (capstan:
    /// `T(anchor) = T(base) exp(-mu phi)` while pulled, `phi` the section's bend).
    #[serde(deserialize_with = "per_tendon")]
    pub lumen_friction_coefficient: [f64; TENDONS],
    /// Mass per length of the section (g/m).
    pub mass_per_length_g_per_m: f64,
    /// Mass at the tip, the transducer (g).
    pub tip_mass_g: f64,
    /// Gravity in the frame of the section's base (m/s^2; x, y, z with z along the straight
    /// section): the orientation of the base in the room. `[0, 0, 0]` turns gravity off.
    pub gravity_m_per_s2: [f64; 3],
}

/// The 6-DoF electromagnetic tracker at the tip (NDI Aurora-like).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Sample rate (Hz).
    pub rate_hz: f64,
    /// RMS of the 3-D position error (mm).
    pub position_rms_mm: f64,
    /// RMS of the orientation error's rotation angle (deg).
    pub orientation_rms_deg: f64,
    /// Seed of the noise generator.
    pub seed: u64,
}

/// Every value of the simulated plant. See [`default_toml`] for the documented default file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlantConfig {
    /// Simulation settings.
    pub sim: SimConfig,
    /// Linear motors and their drivers.
    pub motors: MotorConfig,
    /// Spools.
    pub spools: SpoolConfig,
    /// Tendons.
    pub tendons: TendonConfig,
    /// Tendon-sheath friction.
    pub sheath: SheathConfig,
    /// Proximal shaft and its routing.
    pub shaft: ShaftConfig,
    /// Drifts with time and use.
    pub drift: DriftConfig,
    /// Bending section.
    pub catheter: CatheterConfig,
    /// EM tracker.
    pub tracker: TrackerConfig,
    /// The catheter's identity (the front portion's other values are in the sections above:
    /// see [`super::front`]).
    pub front: FrontSection,
}

/// The catheter's identity, as the memory in its connector holds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct FrontSection {
    /// The catheter's id (none: a catheter without connector memory).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<u32>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substep_hz: 10_000.0,
            quasi_static_every: 10,
        }
    }
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            stroke_mm: 80.0,
            rod_mass_g: 12.0,
            force_continuous_n: 3.6,
            force_peak_n: 10.0,
            thermal_time_constant_s: 15.0,
            speed_max_m_per_s: 1.8,
            accel_max_m_per_s2: 200.0,
            position_gain_per_s: 300.0,
            velocity_bandwidth_hz: 150.0,
            viscous_damping_n_s_per_m: 0.5,
            encoder_resolution_um: 1.0,
            force_noise_n: 0.01,
            noise_seed: 7,
            contact_gap_mm: [12.2, 11.6, 13.1, 12.5],
            magnet_force_n: 0.8,
            magnet_range_mm: 0.4,
        }
    }
}

impl Default for SpoolConfig {
    fn default() -> Self {
        Self { ratio: 3.0 }
    }
}

impl Default for TendonConfig {
    fn default() -> Self {
        Self {
            length_m: [1.0; TENDONS],
            axial_stiffness_n: [6150.0, 6450.0, 6050.0, 6600.0],
            slack_mm: [0.35, 0.25, 0.45, 0.30],
            friction_nodes: DEFAULT_FRICTION_NODES,
        }
    }
}

/// Friction elements per tendon by default: doubling them changes the loop by < 2 % (tested).
pub const DEFAULT_FRICTION_NODES: u32 = 16;

impl Default for SheathConfig {
    fn default() -> Self {
        Self {
            friction_coefficient: [0.20, 0.21, 0.19, 0.20],
            coulomb_n: [0.20, 0.22, 0.18, 0.20],
            viscous_n_s_per_m: [10.0, 10.0, 10.0, 10.0],
        }
    }
}

impl Default for ShaftConfig {
    fn default() -> Self {
        let piece = |length_mm, bend_deg, toward_deg| Piece {
            length_mm,
            bend_deg,
            toward_deg,
        };
        Self {
            length_mm: 850.0,
            axial_stiffness_n: 100_000.0,
            offset_x_mm: [1.2, 0.0, -1.2, 0.0],
            offset_y_mm: [0.0, 1.2, 0.0, -1.2],
            routing: vec![Routing {
                at_s: 0.0,
                ramp_s: 0.0,
                pieces: vec![
                    piece(100.0, 0.0, 0.0),
                    piece(440.0, 360.0, 0.0),
                    piece(100.0, 0.0, 0.0),
                    piece(160.0, 90.0, 90.0),
                ],
            }],
        }
    }
}

impl Default for DriftConfig {
    fn default() -> Self {
        Self {
            friction_rms: 0.08,
            stiffness_rms: 0.03,
            time_constant_s: 60.0,
            friction_wear_per_m: 0.02,
            seed: 11,
        }
    }
}

impl Default for CatheterConfig {
    fn default() -> Self {
        Self {
            length_mm: 62.0,
            kb_nm2: [1.8e-4, 1.7e-4],
            torsional_stiffness_nm2: 1.2e-4,
            axial_stiffness_n: 5000.0,
            offset_x_mm: [1.22, 0.02, -1.17, -0.03],
            offset_y_mm: [0.03, 1.18, -0.02, -1.23],
            stiffening_per_rad2: 0.04,
            lumen_friction_coefficient: [0.08, 0.09, 0.07, 0.08],
            mass_per_length_g_per_m: 12.0,
            tip_mass_g: 0.4,
            gravity_m_per_s2: [0.0, -9.81, 0.0],
        }
    }
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            rate_hz: 40.0,
            position_rms_mm: 0.5,
            orientation_rms_deg: 0.3,
            seed: 42,
        }
    }
}

/// The default plant file, with a comment on every key and `# estimate` on every number that
/// is not from a datasheet, the paper or DESIGN.md. It parses to [`PlantConfig::default`].
pub fn default_toml() -> &'static str {
    DEFAULT_TOML
}

const DEFAULT_TOML: &str = r##"# zeroslack simulated plant: the world the firmware cannot see.
# Units are in the key names. Every key may be left out (it then takes the value shown here);
# unknown keys are refused. "# estimate" marks numbers that are not from a datasheet, the
# paper or DESIGN.md.

[sim]
# Plant integration rate (Hz), 10 kHz ..= 1 MHz.
substep_hz = 10000.0
# Solve the quasi-static parts (tendon friction, bending section) every this many substeps
# (1 ..= 50); the rods and drivers always advance every substep. Every 10 (1 ms, one board
# tick) moves the loop by under 0.01 % from every substep, every 20 by under 0.5 %
# (tests/plant_friction.rs); between solves the spool feels the chain's linear response with
# the section held, so the spool tension steps by up to 16 mN in a tick of the stop ramp at
# 20 and 4 mN at 10 (tests/firmware_states.rs).
quasi_static_every = 10

[motors]
# Faulhaber LM 1483-080-11-C linear motors with their drivers' position loops.
# Stroke (mm): from the part number.
stroke_mm = 80.0
# Moving mass of the rod with its magnet (g).
rod_mass_g = 12.0  # estimate
# Continuous force (N), enforced by an I^2 t limiter.
force_continuous_n = 3.6  # estimate
# Peak force (N): the driver's current limit.
force_peak_n = 10.0  # estimate
# Thermal time constant of the I^2 t limiter (s).
thermal_time_constant_s = 15.0  # estimate
# Speed and acceleration limits of the driver's motion profile.
speed_max_m_per_s = 1.8  # estimate
accel_max_m_per_s2 = 200.0  # estimate
# Cascade position loop: P on position (1/s), PI on velocity (bandwidth, Hz).
position_gain_per_s = 300.0  # estimate
velocity_bandwidth_hz = 150.0  # estimate
# Viscous friction of the rod guide (N*s/m).
viscous_damping_n_s_per_m = 0.5  # estimate
# Encoder resolution (um): reported positions are multiples of it.
encoder_resolution_um = 1.0  # estimate
# Standard deviation of the driver's force estimate (N), and its noise seed.
force_noise_n = 0.01  # estimate
noise_seed = 7
# Travel (mm) from the retracted rod to magnetic contact with the tendon anchor, per motor.
# The rods meet the anchors ~12 mm into the stroke, so a paid-out tendon can follow the
# full +-160 degree envelope (3.4 mm of tendon, 10 mm of rod) without reaching the retracted end.
contact_gap_mm = [12.2, 11.6, 13.1, 12.5]  # estimate
# Magnetic attraction just before contact (N) and its decay length (mm):
# F = magnet_force_n * exp(-gap / magnet_range_mm).
magnet_force_n = 0.8  # estimate
magnet_range_mm = 0.4  # estimate

[spools]
# Motor displacement per tendon displacement, tendon tension per motor force (paper: 3:1).
ratio = 3.0

[tendons]
# Unstretched length from spool to tip (m): ~90 mm in the handle to the spools, the shaft
# and the bending section (a 90 cm AcuNav-class working length).
length_m = [1.0, 1.0, 1.0, 1.0]  # estimate
# Axial stiffness EA (N): 0.2 mm steel stretches ~0.16 mm per newton over 1 m (6.3e3 N),
# here within +-5 % per tendon.
axial_stiffness_n = [6150.0, 6450.0, 6050.0, 6600.0]  # estimate
# Slack at magnetic contact (mm of tendon), taken up before the tendon carries tension.
slack_mm = [0.35, 0.25, 0.45, 0.30]  # estimate
# Friction elements along each sheath (1 ..= 64), each solved to stick-slip equilibrium
# every step. The loop width changes by < 2 % from 16 to 32 and 32 to 64 (tested); more cost
# more time per substep.
friction_nodes = 16

[sheath]
# Tendon-sheath friction along the proximal shaft: each element holds a tension difference
# up to mu * (its wrap angle) * T + coulomb / nodes (the capstan law, normal load = tension x
# curvature, plus a tension-independent part), plus viscous drag while it slides.
# Friction coefficient of steel wire on a PTFE liner: 0.05-0.2 in tendon-sheath experiments
# (Kaneko et al. 1991; Palli and Melchiorri 2006; Agrawal, Peine and Yao, T-RO 2010, whose
# fitted values for a steel cable in a coiled conduit fall in this range); chosen at its upper
# end, with the shaft's routing below, so that the paper's protocol shows a loop of the
# paper's ~20 degrees (identification, see README), within +-5 % per tendon.
friction_coefficient = [0.20, 0.21, 0.19, 0.20]  # estimate
# Tension-independent friction summed along the sheath (N): liner preload and the tendon's own
# bending stiffness in the bends, a small part beside the capstan term (Wang, Sun and Phee,
# Robotica 2013, model such an offset for a sheath in flexible configurations).
coulomb_n = [0.20, 0.22, 0.18, 0.20]  # estimate
# Viscous drag of the lubricated contact, summed along the sheath (N*s/m): small, tendon-sheath
# friction depends weakly on speed (Kaneko et al.; Agrawal et al.): 10 N*s/m is 0.013 N at the
# experiment's 1.3 mm/s, ~1 % of the tension.
viscous_n_s_per_m = [10.0, 10.0, 10.0, 10.0]  # estimate

[shaft]
# The catheter's proximal shaft, the tendons' sheath from the handle to the bending section.
# Length (mm): a 90 cm working length less the bending section.
length_mm = 850.0  # estimate
# Axial stiffness EA (N): it shortens by (total tendon tension) x length / EA. A braided
# polymer wall of ~5 mm^2 (10 Fr, 3.3 mm outside) at ~1 GPa would be ~5 kN and shorten by
# ~0.6 mm under 4 N; steerable shafts carry closed-pitch steel compression coils against
# exactly this (~0.5 mm^2 of steel at 200 GPa: ~100 kN).
axial_stiffness_n = 100000.0  # estimate
# Where the tendons run in the shaft (mm from its axis): the wall lumens of the bending
# section's nominal layout (DESIGN.md: 1.2 mm at 0/90/180/270 degrees).
offset_x_mm = [1.2, 0.0, -1.2, 0.0]  # estimate
offset_y_mm = [0.0, 1.2, 0.0, -1.2]  # estimate
# Routing: the shaft's curvature along its length, as pieces of constant curvature from the
# handle (length_mm, bend_deg turned through, toward_deg: the direction it turns toward in
# the cross-section, 0 = +x, 90 = +y); past the last piece it is straight. Several
# [[shaft.routing]] entries make a schedule: each holds from at_s (plant time, s; the first
# at 0), reached from the previous one linearly over ramp_s. The tendons' lengths and slack
# are those of the catheter as first routed; re-routing changes their paths. The bench
# routing here: a full loop of 70 mm radius and a quarter turn of 100 mm radius, 450 degrees
# in all (an estimate of a catheter coiled on a test bed; the paper does not give its
# routing).
[[shaft.routing]]
# From plant time 0 (s), reached at once (s).
at_s = 0.0
ramp_s = 0.0
# Pieces from the handle (mm, deg, deg).
pieces = [
  { length_mm = 100.0, bend_deg = 0.0 },
  { length_mm = 440.0, bend_deg = 360.0, toward_deg = 0.0 },
  { length_mm = 100.0, bend_deg = 0.0 },
  { length_mm = 160.0, bend_deg = 90.0, toward_deg = 90.0 },
]

[drift]
# Slow drifts, so repeated trials differ as on a bench: friction (each tendon) and the bending
# stiffness wander as Ornstein-Uhlenbeck processes of this relative RMS and time constant
# (lubrication, temperature, the polymer's creep), and friction grows with use.
friction_rms = 0.08  # estimate
stiffness_rms = 0.03  # estimate
time_constant_s = 60.0  # estimate
# Relative growth of friction per metre of tendon travel at the spool (1/m).
friction_wear_per_m = 0.02  # estimate
seed = 11

[catheter]
# Bending section of a 10 Fr (3.3 mm) AcuNav-type ICE catheter: the plant's true values,
# unknown to the controller (whose nominal is 60 mm and 2.0e-4 N*m^2).
# Length (mm): DESIGN.md's ~60 mm, 2 mm longer than the controller's nominal.
length_mm = 62.0  # estimate
# Bending stiffness about x and y at small curvature (N*m^2): 160 degrees each way at
# ~9 N of tendon tension difference (1.2 mm arms, stiffening included), unequal in the
# two planes.
kb_nm2 = [1.8e-4, 1.7e-4]  # estimate
# Torsional stiffness GJ (N*m^2): EI / (1 + nu) of an isotropic tube, nu ~ 0.45 (polymer).
# Only the Cosserat reference solve has torsion.
torsional_stiffness_nm2 = 1.2e-4  # estimate
# Axial stiffness EA (N): the jacket alone (E = kb / I of a 3.3 mm section, ~31 MPa) gives
# ~270 N; a coil or cut-tube spine, which steerable sections have to carry the tendons' load,
# about an order of magnitude more. 4 N of tendon load shortens the section by 0.05 mm.
axial_stiffness_n = 5000.0  # estimate
# Tendon offsets from the central axis (mm): nominally 1.2 mm at 0/90/180/270 degrees
# (DESIGN.md), each off by a few hundredths.
offset_x_mm = [1.22, 0.02, -1.17, -0.03]  # estimate
offset_y_mm = [0.03, 1.18, -0.02, -1.23]  # estimate
# Stiffening with curvature (1/rad^2): moment = Kb u (1 + s (L |u|)^2) (with Kb_x = Kb_y;
# the law is hyperelastic, see the catheter module), u the local
# curvature; 4 % stiffer at 1 rad (57 degrees) of bend.
stiffening_per_rad2 = 0.04  # estimate
# Friction of each steel tendon in its PTFE-lined lumen along the section: PTFE on steel
# is 0.04-0.10 dry (polymer handbooks); capstan along the section's bend.
lumen_friction_coefficient = [0.08, 0.09, 0.07, 0.08]  # estimate
# Mass per length (g/m): 8.6 mm^2 of section, polymer at 1.1-1.4 g/cm^3 with four steel
# tendons and the array's cable.
mass_per_length_g_per_m = 12.0  # estimate
# Mass at the tip (g): the transducer and its housing, ~10 mm of the 3.3 mm shaft.
tip_mass_g = 0.4  # estimate
# Gravity in the frame of the section's base (m/s^2): the base's orientation in the room.
# On the bench the section lies horizontal with the base's +y up, so gravity bends it in
# the AP plane. [0, 0, -9.81] hangs it tip up, [0, 0, 0] turns gravity off (a section in a
# liquid of its own density).
gravity_m_per_s2 = [0.0, -9.81, 0.0]  # estimate

[tracker]
# 6-DoF EM sensor at the tip (NDI Aurora-like). Sample rate (Hz), at most 1 kHz.
rate_hz = 40.0
# RMS of the 3-D position error (mm) and of the orientation error's angle (deg).
position_rms_mm = 0.5
orientation_rms_deg = 0.3
# Seed of the noise generator.
seed = 42

[front]
# The catheter (front portion) is [front], motors.contact_gap_mm, [tendons], [sheath],
# [shaft], [drift] and [catheter]; a catheter file for firmware-sim --catheter holds only
# those. Its id, as the memory in its connector holds it (leave it out: no id).
# id = 1
"##;

impl PlantConfig {
    /// Parses and validates a plant file's text; `file` names it in error messages.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, PlantConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| PlantConfigError::Parse {
            file: file.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        cfg.validate().map_err(|error| PlantConfigError::Invalid {
            file: file.to_owned(),
            error,
        })?;
        Ok(cfg)
    }

    /// Reads, parses and validates a plant file.
    pub fn load(path: &Path) -> Result<Self, PlantConfigError> {
        let (text, file) = read_file(path)?;
        Self::from_toml_str(&text, &file)
    }

    /// The file text for this configuration (without comments).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// The plant's true bending-section and tendon values as the controller's parameter type
    /// (tension bounds and actuator limits at their defaults). For tests and analysis only:
    /// the controller is calibrated separately and never reads the plant.
    pub fn true_catheter_params(&self) -> zeroslack_core::params::CatheterParams<TENDONS> {
        zeroslack_core::params::CatheterParams::<TENDONS> {
            l0: self.catheter.length_mm * 1e-3,
            kb: self.catheter.kb_nm2,
            dx: self.catheter.offset_x_mm.map(|v| v * 1e-3),
            dy: self.catheter.offset_y_mm.map(|v| v * 1e-3),
            lt: self.tendons.length_m,
            kt: self.tendons.axial_stiffness_n,
            spool_ratio: self.spools.ratio,
            stroke: self.motors.stroke_mm * 1e-3,
            ..zeroslack_core::params::CatheterParams::<TENDONS>::default()
        }
    }

    /// Checks every value; the error names the first offending key.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        let s = &self.sim;
        within(
            "sim.substep_hz",
            s.substep_hz,
            MIN_SUBSTEP_HZ,
            MAX_SUBSTEP_HZ,
        )?;
        if !(1..=50).contains(&s.quasi_static_every) {
            return Err(invalid("sim.quasi_static_every", "must be in 1 ..= 50"));
        }

        let m = &self.motors;
        positive("motors.stroke_mm", m.stroke_mm)?;
        positive("motors.rod_mass_g", m.rod_mass_g)?;
        positive("motors.force_continuous_n", m.force_continuous_n)?;
        positive("motors.force_peak_n", m.force_peak_n)?;
        if m.force_continuous_n > m.force_peak_n {
            return Err(invalid(
                "motors.force_continuous_n",
                "must be <= motors.force_peak_n",
            ));
        }
        positive("motors.thermal_time_constant_s", m.thermal_time_constant_s)?;
        positive("motors.speed_max_m_per_s", m.speed_max_m_per_s)?;
        positive("motors.accel_max_m_per_s2", m.accel_max_m_per_s2)?;
        positive("motors.position_gain_per_s", m.position_gain_per_s)?;
        positive("motors.velocity_bandwidth_hz", m.velocity_bandwidth_hz)?;
        if m.velocity_bandwidth_hz * 2.0 * std::f64::consts::PI > 0.2 * s.substep_hz {
            return Err(invalid(
                "motors.velocity_bandwidth_hz",
                "is too high for sim.substep_hz (2 pi f must be <= 0.2 substep_hz)",
            ));
        }
        if m.position_gain_per_s > 0.5 * m.velocity_bandwidth_hz * 2.0 * std::f64::consts::PI {
            return Err(invalid(
                "motors.position_gain_per_s",
                "must be <= pi * motors.velocity_bandwidth_hz (loop stability)",
            ));
        }
        non_negative(
            "motors.viscous_damping_n_s_per_m",
            m.viscous_damping_n_s_per_m,
        )?;
        positive("motors.encoder_resolution_um", m.encoder_resolution_um)?;
        non_negative("motors.force_noise_n", m.force_noise_n)?;
        for (i, g) in m.contact_gap_mm.iter().enumerate() {
            let key = format!("motors.contact_gap_mm[{i}]");
            positive(&key, *g)?;
            if *g >= 0.5 * m.stroke_mm {
                return Err(invalid(&key, "must be < half of motors.stroke_mm"));
            }
        }
        non_negative("motors.magnet_force_n", m.magnet_force_n)?;
        positive("motors.magnet_range_mm", m.magnet_range_mm)?;

        positive("spools.ratio", self.spools.ratio)?;

        let t = &self.tendons;
        each(&t.length_m, "tendons.length_m", positive)?;
        each(&t.axial_stiffness_n, "tendons.axial_stiffness_n", positive)?;
        each(&t.slack_mm, "tendons.slack_mm", non_negative)?;
        if !(1..=MAX_FRICTION_NODES).contains(&t.friction_nodes) {
            return Err(invalid(
                "tendons.friction_nodes",
                &format!("must be in 1 ..= {MAX_FRICTION_NODES}"),
            ));
        }

        let sh = &self.sheath;
        each(
            &sh.friction_coefficient,
            "sheath.friction_coefficient",
            non_negative,
        )?;
        each(&sh.coulomb_n, "sheath.coulomb_n", non_negative)?;
        each(
            &sh.viscous_n_s_per_m,
            "sheath.viscous_n_s_per_m",
            non_negative,
        )?;

        self.validate_shaft()?;
        let d = &self.drift;
        within("drift.friction_rms", d.friction_rms, 0.0, 0.2)?;
        within("drift.stiffness_rms", d.stiffness_rms, 0.0, 0.2)?;
        within("drift.time_constant_s", d.time_constant_s, 1.0, 1e6)?;
        within("drift.friction_wear_per_m", d.friction_wear_per_m, 0.0, 1.0)?;

        let c = &self.catheter;
        positive("catheter.length_mm", c.length_mm)?;
        each(&c.kb_nm2, "catheter.kb_nm2", positive)?;
        each(&c.offset_x_mm, "catheter.offset_x_mm", finite)?;
        each(&c.offset_y_mm, "catheter.offset_y_mm", finite)?;
        non_negative("catheter.stiffening_per_rad2", c.stiffening_per_rad2)?;
        positive(
            "catheter.torsional_stiffness_nm2",
            c.torsional_stiffness_nm2,
        )?;
        positive("catheter.axial_stiffness_n", c.axial_stiffness_n)?;
        for (i, mu) in c.lumen_friction_coefficient.iter().enumerate() {
            let key = format!("catheter.lumen_friction_coefficient[{i}]");
            non_negative(&key, *mu)?;
            if *mu > 1.0 {
                return Err(invalid(&key, "must be <= 1"));
            }
        }
        non_negative(
            "catheter.mass_per_length_g_per_m",
            c.mass_per_length_g_per_m,
        )?;
        non_negative("catheter.tip_mass_g", c.tip_mass_g)?;
        each(&c.gravity_m_per_s2, "catheter.gravity_m_per_s2", finite)?;
        if c.gravity_m_per_s2.iter().map(|g| g * g).sum::<f64>() > 100.0 * 100.0 {
            return Err(invalid(
                "catheter.gravity_m_per_s2",
                "must be at most 100 m/s^2 in magnitude",
            ));
        }
        let mut minor: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for (i, (xi, yi)) in c.offset_x_mm.iter().zip(c.offset_y_mm.iter()).enumerate() {
            scale = scale.max(xi.hypot(*yi));
            for (xj, yj) in c.offset_x_mm.iter().zip(c.offset_y_mm.iter()).skip(i + 1) {
                minor = minor.max((xi * yj - yi * xj).abs());
            }
        }
        if !(scale > 0.0 && minor > 1e-6 * scale * scale) {
            return Err(invalid(
                "catheter.offset_x_mm",
                "and catheter.offset_y_mm must span both bending axes",
            ));
        }

        let tr = &self.tracker;
        positive("tracker.rate_hz", tr.rate_hz)?;
        if tr.rate_hz > MAX_TRACKER_HZ {
            return Err(invalid(
                "tracker.rate_hz",
                &format!("must be <= {MAX_TRACKER_HZ}"),
            ));
        }
        if tr.rate_hz > s.substep_hz {
            return Err(invalid("tracker.rate_hz", "must be <= sim.substep_hz"));
        }
        non_negative("tracker.position_rms_mm", tr.position_rms_mm)?;
        non_negative("tracker.orientation_rms_deg", tr.orientation_rms_deg)?;
        Ok(())
    }
}

impl PlantConfig {
    /// The shaft: its length against the tendons', its stiffness, the tendons' offsets, and
    /// every routing (times in order, pieces within the shaft and no sharper than
    /// [`MAX_CURVATURE_PER_M`], each friction element's capstan factor below 1 at the largest
    /// friction the drift can reach).
    fn validate_shaft(&self) -> Result<(), InvalidValue> {
        let sh = &self.shaft;
        positive("shaft.length_mm", sh.length_mm)?;
        positive("shaft.axial_stiffness_n", sh.axial_stiffness_n)?;
        each(&sh.offset_x_mm, "shaft.offset_x_mm", finite)?;
        each(&sh.offset_y_mm, "shaft.offset_y_mm", finite)?;
        for (i, l) in self.tendons.length_m.iter().enumerate() {
            // The handle's free length must stay (at least 1 mm).
            if l * 1e3 < sh.length_mm + self.catheter.length_mm + 1.0 {
                return Err(invalid(
                    &format!("tendons.length_m[{i}]"),
                    "must exceed shaft.length_mm + catheter.length_mm by at least 1 mm",
                ));
            }
        }
        if sh.routing.len() > MAX_ROUTINGS {
            return Err(invalid(
                "shaft.routing",
                &format!("must have at most {MAX_ROUTINGS} entries"),
            ));
        }
        let le = sh.length_mm * 1e-3 / f64::from(self.tendons.friction_nodes.max(1));
        let mu_max = self
            .sheath
            .friction_coefficient
            .iter()
            .fold(0.0_f64, |m, v| m.max(*v))
            * super::drift::MAX_SCALE;
        let mut last_end = 0.0;
        for (r, route) in sh.routing.iter().enumerate() {
            let key = |k: &str| format!("shaft.routing[{r}].{k}");
            non_negative(&key("at_s"), route.at_s)?;
            non_negative(&key("ramp_s"), route.ramp_s)?;
            if r == 0 && route.at_s != 0.0 {
                return Err(invalid(&key("at_s"), "must be 0 for the first routing"));
            }
            if route.at_s < last_end {
                return Err(invalid(
                    &key("at_s"),
                    "must be >= the previous routing's at_s + ramp_s",
                ));
            }
            last_end = route.at_s + route.ramp_s;
            if !last_end.is_finite() {
                return Err(invalid(&key("ramp_s"), "must keep at_s + ramp_s finite"));
            }
            if route.pieces.len() > MAX_PIECES {
                return Err(invalid(
                    &key("pieces"),
                    &format!("must have at most {MAX_PIECES} pieces"),
                ));
            }
            let mut total = 0.0;
            for (p, piece) in route.pieces.iter().enumerate() {
                let pk = |k: &str| format!("shaft.routing[{r}].pieces[{p}].{k}");
                let Piece {
                    length_mm,
                    bend_deg,
                    toward_deg,
                } = *piece;
                positive(&pk("length_mm"), length_mm)?;
                non_negative(&pk("bend_deg"), bend_deg)?;
                finite(&pk("toward_deg"), toward_deg)?;
                let kappa = bend_deg.to_radians() / (length_mm * 1e-3);
                if kappa > MAX_CURVATURE_PER_M {
                    return Err(invalid(
                        &pk("bend_deg"),
                        &format!(
                            "per length must be at most {MAX_CURVATURE_PER_M} 1/m (a 5 mm radius)"
                        ),
                    ));
                }
                if mu_max * kappa * le >= 1.0 {
                    return Err(invalid(
                        &pk("bend_deg"),
                        "is too sharp for the friction elements: sheath.friction_coefficient x \
                         1.5 (drift) x curvature x element length must be < 1 (more \
                         tendons.friction_nodes)",
                    ));
                }
                total += length_mm;
            }
            if total > sh.length_mm * (1.0 + 1e-12) {
                return Err(invalid(
                    &key("pieces"),
                    "must add up to at most shaft.length_mm",
                ));
            }
        }
        Ok(())
    }
}

fn within(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), InvalidValue> {
    finite(key, v)?;
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(key, &format!("must be in {lo} ..= {hi}")))
    }
}

fn invalid(key: &str, rule: &str) -> InvalidValue {
    InvalidValue {
        key: key.to_owned(),
        rule: rule.to_owned(),
    }
}

fn finite(key: &str, v: f64) -> Result<(), InvalidValue> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, "must be finite"))
    }
}

fn positive(key: &str, v: f64) -> Result<(), InvalidValue> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, "must be > 0"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), InvalidValue> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, "must be >= 0"))
    }
}

fn each(
    list: &[f64],
    key: &str,
    check: fn(&str, f64) -> Result<(), InvalidValue>,
) -> Result<(), InvalidValue> {
    for (i, v) in list.iter().enumerate() {
        check(&format!("{key}[{i}]"), *v)?;
    }
    Ok(())
}

/// The text of the file at `path` and its name as errors show it.
pub(super) fn read_file(path: &Path) -> Result<(String, String), PlantConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| PlantConfigError::Io {
        file: file.clone(),
        source,
    })?;
    Ok((text, file))
}
