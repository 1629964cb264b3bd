//! The simulated plant: the world the firmware cannot see.
//!
//! ```text
//! drivers (cascade position loops) -> rods -> magnets -> 3:1 spools
//!   -> elastic tendons with slack, in sheaths through the proximal shaft with distributed
//!      capstan friction (stick-slip per element; the shaft's routing bends and re-routes
//!      on a schedule, changing the tendons' paths; it shortens under their load)
//!   -> bending section (its own statics, pieces of constant curvature) -> tip pose
//!   -> EM tracker (noisy, 40 Hz; a separate device)
//! ```
//!
//! [`Plant::step`] advances one substep (at least 10 kHz): each driver computes its force from
//! the encoder, each rod moves under driver force, tendon load and magnet attraction; every
//! `sim.quasi_static_every` substeps each tendon's chain is solved to its exact stick-slip
//! equilibrium ([`tendon`]) together with the bending section's statics ([`catheter`]) at its
//! distal end (the chain's distal segment is a spring of the section for each stick-slip set,
//! [`tendon::Tendons::solve_with_end`]); the
//! tracker samples when due. Friction and bending stiffness drift slowly ([`drift`]).
//!
//! The firmware reaches the plant only through the drivers' commands and readings
//! ([`Plant::set_enabled_all`], [`Plant::set_setpoints`], [`Plant::encoder_positions`],
//! [`Plant::force_readings`]); the tracker and the truth accessors are for the host,
//! evaluation and tests.
//!
//! Every value comes from a [`PlantConfig`] (a TOML file, see [`default_toml`]).

pub mod catheter;
pub mod config;
pub mod drift;
pub mod front;
pub mod lanes;
pub mod motor;
pub mod routing;
pub mod tendon;
pub mod tracker;

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

pub use catheter::TipPose;
use catheter::{Bending, Section};
pub use config::{InvalidValue, PlantConfig, PlantConfigError, TENDONS, default_toml};
use drift::Drift;
pub use front::{AttachError, FAN_LOCK_M, FrontConfig};
use lanes::{Lanes, Mask};
use motor::{Drives, MotorParams};
use routing::{Schedule, arms_from_offsets_mm};
pub use tendon::SolveStats;
use tendon::{TendonParams, Tendons};
use tracker::Tracker;
pub use tracker::TrackerSample;

/// Why a plant call was refused. Nothing changes when one is returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The configuration has an invalid value.
    #[error("plant configuration: {0}")]
    Config(#[from] InvalidValue),
    /// A time step is NaN, infinite, not positive, or longer than one substep.
    #[error("time step {dt_s} s must be finite, > 0 and <= the substep {max_s} s")]
    Step {
        /// The step asked for (s).
        dt_s: f64,
        /// The substep (s).
        max_s: f64,
    },
    /// A duration is NaN, infinite or negative.
    #[error("duration {0} s must be finite and >= 0")]
    Duration(f64),
}

/// The simulated motors, spools, tendons, sheaths, bending section and tracker.
#[derive(Debug, Clone)]
pub struct Plant {
    config: PlantConfig,
    substep: f64,
    time: f64,
    substeps: u64,
    ratio: f64,
    motor_params: MotorParams,
    drives: Drives,
    tendon_params: TendonParams,
    tendons: Tendons,
    bending: Bending,
    tracker: Tracker,
    force_noise: f64,
    noise_seed: u64,
    /// Displacement (m) of each tendon's proximal end, as of the last substep.
    tendon_ends: Lanes,
    /// Solve the quasi-static parts every this many substeps.
    qs_every: u32,
    /// Substeps and time (s) since the last quasi-static solve.
    qs_count: u32,
    qs_elapsed: f64,
    /// The shaft's routings, discretised for the sheath, and the phase last applied.
    schedule: Schedule,
    routing_phase: Option<(usize, bool)>,
    /// Each element's wrap angle (rad) under the present routing.
    wrap: Vec<f64>,
    /// Nominal friction coefficients and the drift that scales them (and the bending
    /// stiffness); quasi-static solves until the drift is next applied.
    mu: Lanes,
    drift: Drift,
    drift_countdown: u32,
    /// Whether the catheter (front portion) is attached.
    attached: bool,
}

/// Most quasi-static solves [`Plant::settle`] makes when the plant is built.
const REST_SOLVES: usize = 1000;

/// A solve that moves no friction node and no tendon end by more than this (m) finds the
/// plant at rest.
const REST_TOL_M: f64 = 1e-14;

/// Where a rod would meet an anchor with no catheter attached (m): beyond any stroke.
const DETACHED_CONTACT_M: f64 = 1.0;

/// Quasi-static solves between updates of the drifts (100 ms at the default rates; they move
/// over tens of seconds).
const DRIFT_EVERY: u32 = 50;

impl Default for Plant {
    /// The default plant ([`PlantConfig::default`], which is valid: tested).
    fn default() -> Self {
        Self::build(PlantConfig::default())
    }
}

impl Plant {
    /// Validates `config` and builds the plant at rest: rods retracted at 0, drivers
    /// disabled, the tendons slack at the spools and settled on their routed sheaths with the
    /// bending section under its own weight (`settle`), time 0.
    pub fn new(config: PlantConfig) -> Result<Self, PlantError> {
        config.validate()?;
        Ok(Self::build(config))
    }

    fn build(config: PlantConfig) -> Self {
        let m = &config.motors;
        let mass = m.rod_mass_g * 1e-3;
        let w = 2.0 * std::f64::consts::PI * m.velocity_bandwidth_hz;
        let kv = mass * w;
        let motor_params = MotorParams {
            stroke: m.stroke_mm * 1e-3,
            mass,
            force_continuous: m.force_continuous_n,
            force_peak: m.force_peak_n,
            thermal_tau: m.thermal_time_constant_s,
            speed_max: m.speed_max_m_per_s,
            accel_max: m.accel_max_m_per_s2,
            kp: m.position_gain_per_s,
            kv,
            ki: kv * w / 4.0,
            damping: m.viscous_damping_n_s_per_m,
            resolution: m.encoder_resolution_um * 1e-6,
            inv_mass: 1.0 / mass,
            inv_resolution: 1.0 / (m.encoder_resolution_um * 1e-6),
            inv_thermal_tau: 1.0 / m.thermal_time_constant_s,
            force_continuous_sq: m.force_continuous_n * m.force_continuous_n,
            magnet_force: m.magnet_force_n,
            magnet_range: m.magnet_range_mm * 1e-3,
        };
        let drives = Drives::new(m.contact_gap_mm.map(|g| g * 1e-3));
        let t = &config.tendons;
        let sh = &config.sheath;
        let shaft = &config.shaft;
        let c = &config.catheter;
        let n = t.friction_nodes.max(1) as usize;
        let nf = n as f64;
        let (ls, l0) = (shaft.length_mm * 1e-3, c.length_mm * 1e-3);
        let le = ls / nf;
        // Segment lengths: the handle's free length and half an element, whole elements, half
        // an element and the bending section.
        let seg_len = |i: usize, j: usize| -> f64 {
            if j == 0 {
                lane(&t.length_m, i) - ls - l0 + 0.5 * le
            } else if j == n {
                0.5 * le + l0
            } else {
                le
            }
        };
        let tendon_params = TendonParams {
            k: (0..=n)
                .map(|j| {
                    Lanes::new(std::array::from_fn(|i| {
                        lane(&t.axial_stiffness_n, i) / seg_len(i, j)
                    }))
                })
                .collect(),
            slack: Lanes::new(t.slack_mm.map(|v| v * 1e-3)),
            f: Lanes::new(sh.coulomb_n.map(|v| v / nf)),
            cv: Lanes::new(sh.viscous_n_s_per_m.map(|v| v / nf)),
            sheath_len: (0..=n)
                .map(|j| if j == 0 || j == n { 0.5 * le } else { le })
                .collect(),
            shaft_compliance: 1.0 / shaft.axial_stiffness_n,
        };
        let schedule = Schedule::new(
            &shaft.routing,
            ls,
            n,
            arms_from_offsets_mm(&shaft.offset_x_mm, &shaft.offset_y_mm),
        );
        let tendons = Tendons::new(n, tendon_params.slack);
        let bending = Bending::new(
            Section::from_config(c),
            tendon_params.distal_k(),
            t.axial_stiffness_n,
        );
        let d = &config.drift;
        let drift = Drift::new(
            d.friction_rms,
            d.stiffness_rms,
            d.time_constant_s,
            d.friction_wear_per_m,
            d.seed,
        );
        let tr = &config.tracker;
        let tracker = Tracker::new(
            tr.rate_hz,
            tr.position_rms_mm * 1e-3,
            tr.orientation_rms_deg.to_radians(),
            tr.seed,
        );
        let mut plant = Self {
            substep: 1.0 / config.sim.substep_hz,
            time: 0.0,
            substeps: 0,
            ratio: config.spools.ratio,
            motor_params,
            drives,
            tendon_params,
            tendons,
            bending,
            tracker,
            force_noise: m.force_noise_n,
            noise_seed: m.noise_seed,
            tendon_ends: Lanes::splat(0.0),
            qs_every: config.sim.quasi_static_every.max(1),
            qs_count: 0,
            qs_elapsed: 0.0,
            schedule,
            routing_phase: None,
            wrap: vec![0.0; n],
            mu: Lanes::new(sh.friction_coefficient),
            drift,
            drift_countdown: 0,
            attached: true,
            config,
        };
        plant.update_world(0.0);
        plant.settle();
        plant
    }

    /// Solves the tendons' chains and the bending section together over an interval of `h`
    /// (s) for the present proximal ends.
    #[inline(always)]
    fn solve_quasi_static(&mut self, h: f64) {
        let bending = &mut self.bending;
        self.tendons
            .solve_with_end(self.tendon_ends, h, &self.tendon_params, |spring| {
                bending.equilibrium(spring.a, spring.k);
                bending.tendon_ends()
            });
        bending.follow_slide();
    }

    /// Brings the tendons and the section to rest where they were built (the shaft routed, the
    /// section under its weight, the shaft compressed under whatever load the routing puts
    /// on the tendons), as if held so before time 0 with the drivers disabled: quasi-static
    /// solves at the plant's interval until one moves no node and no tendon end by more than
    /// [`REST_TOL_M`], at most [`REST_SOLVES`]. The solver's statistics start after it.
    fn settle(&mut self) {
        let h = self.substep * f64::from(self.qs_every);
        for _ in 0..REST_SOLVES {
            let nodes = self.tendons.all_nodes();
            let ends = self.bending.tendon_ends();
            self.solve_quasi_static(h);
            let moved = self.tendons.largest_move_since(&nodes);
            let end_moved = (self.bending.tendon_ends() - ends).abs().to_array();
            if moved.max(end_moved.iter().copied().fold(0.0, f64::max)) <= REST_TOL_M {
                break;
            }
        }
        self.tendons.reset_stats();
    }

    /// Applies the shaft's routing at time `t` (s) where it changed, and the drifts when due.
    fn update_world(&mut self, t: f64) {
        let phase = self.schedule.phase(t);
        let rerouted = self.routing_phase != Some(phase) || phase.1;
        if rerouted {
            let d = self.schedule.at(t);
            self.tendons.set_bend(&d.shortening, &self.tendon_params);
            self.wrap = d.wrap;
            self.routing_phase = Some(phase);
        }
        if self.drift_countdown == 0 || rerouted {
            let (friction, stiffness) = if self.drift.is_active() {
                self.drift.scales(t)
            } else {
                (Lanes::splat(1.0), 1.0)
            };
            self.tendons.set_friction(self.mu * friction, &self.wrap);
            self.bending.set_stiffness_scale(stiffness);
            self.drift_countdown = DRIFT_EVERY;
        }
        self.drift_countdown -= 1;
    }

    /// How the tendons' friction solves went: steps, tridiagonal solves, the most any step
    /// took and the steps that reached the bound ([`tendon::max_solves`]).
    pub fn friction_stats(&self) -> SolveStats {
        self.tendons.stats()
    }

    /// The configuration the plant was built from, with the front portion of the catheter
    /// attached last (see [`Self::attached`]).
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// Whether a catheter is attached.
    pub fn attached(&self) -> bool {
        self.attached
    }

    /// The attached catheter's id (`[front] id`), if one is attached and has an id.
    pub fn catheter_id(&self) -> Option<u32> {
        self.config.front.id.filter(|_| self.attached)
    }

    /// A latched rod retracted into the fan lock parts from its anchor, which stays there.
    fn fan_lock(&mut self) {
        let caught = self.drives.latched & self.drives.positions().le(Lanes::splat(FAN_LOCK_M));
        if caught.any() {
            self.drives.latched = self.drives.latched & !caught;
        }
    }

    /// Detaches the catheter, every rod being in the fan lock; returns its values. The rods
    /// then meet no anchor.
    pub fn detach(&mut self) -> Result<FrontConfig, AttachError> {
        if !self.attached {
            return Err(AttachError::Empty);
        }
        front::rod_forward(&self.rod_positions())?;
        self.attached = false;
        self.drives.contact = Lanes::splat(DETACHED_CONTACT_M);
        self.drives.latched = Mask::splat(false);
        self.tendon_ends = Lanes::splat(0.0);
        Ok(FrontConfig::of(&self.config))
    }

    /// Attaches the catheter `front` (no catheter being attached, every rod in the fan lock):
    /// its tendons unloaded, its bending section straight, its drifts from their start. The
    /// back portion (rods, drivers, tracker) and the clock carry on.
    pub fn attach(&mut self, front: &FrontConfig) -> Result<(), AttachError> {
        if self.attached {
            return Err(AttachError::Occupied);
        }
        front::rod_forward(&self.rod_positions())?;
        let config = front.on(&self.config);
        config.validate()?;
        let mut fresh = Self::build(config);
        fresh.drives = self.drives.clone();
        fresh.drives.contact = Lanes::new(front.contact_gap_mm.map(|g| g * 1e-3));
        fresh.drives.latched = Mask::splat(false);
        fresh.tracker = self.tracker.clone();
        fresh.time = self.time;
        fresh.substeps = self.substeps;
        fresh.qs_count = self.qs_count;
        fresh.qs_elapsed = self.qs_elapsed;
        fresh.routing_phase = None;
        fresh.drift_countdown = 0;
        fresh.update_world(fresh.time);
        *self = fresh;
        Ok(())
    }

    /// The substep (s): `1 / sim.substep_hz`.
    pub fn substep_s(&self) -> f64 {
        self.substep
    }

    /// Plant time (s) since it was built.
    pub fn time_s(&self) -> f64 {
        self.time
    }

    /// Substeps taken since it was built.
    pub fn substeps(&self) -> u64 {
        self.substeps
    }

    /// Advances the plant by `dt` (s), at most one substep.
    pub fn step(&mut self, dt: f64) -> Result<(), PlantError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= self.substep * (1.0 + 1e-9)) {
            return Err(PlantError::Step {
                dt_s: dt,
                max_s: self.substep,
            });
        }
        self.substep_unchecked(dt);
        Ok(())
    }

    /// Advances the plant by `duration` (s) in equal substeps no longer than the configured
    /// one (a 1 ms advance at 10 kHz is exactly 10 substeps).
    pub fn advance(&mut self, duration: f64) -> Result<(), PlantError> {
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(PlantError::Duration(duration));
        }
        if duration == 0.0 {
            return Ok(());
        }
        let steps = (duration / self.substep - 1e-9).ceil().max(1.0);
        let dt = duration / steps;
        // `steps` is finite and >= 1; durations beyond u64 substeps are not meaningful.
        let n = steps.min(u64::MAX as f64) as u64;
        self.substeps_n(n, dt);
        Ok(())
    }

    /// `n` substeps of `dt` (s). On x86-64 processors with AVX2 (detected at run time, the
    /// answer cached) they run in a copy of the code compiled for it: the lane operations take
    /// the three-operand VEX forms (~3 % faster on a board tick). The IEEE results are the
    /// same: AVX2 does not enable FMA, and nothing is contracted without it.
    fn substeps_n(&mut self, n: u64, dt: f64) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            #[allow(unsafe_code)]
            // SAFETY: the processor has AVX2 (checked just above).
            unsafe {
                self.substeps_avx2(n, dt)
            };
            return;
        }
        for _ in 0..n {
            self.substep_unchecked(dt);
        }
    }

    /// [`Self::substeps_n`] compiled for AVX2 (the substep and everything it calls inline
    /// into it).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn substeps_avx2(&mut self, n: u64, dt: f64) {
        for _ in 0..n {
            self.substep_unchecked(dt);
        }
    }

    #[inline(always)]
    fn substep_unchecked(&mut self, dt: f64) {
        let inv_ratio = 1.0 / self.ratio;
        // 1. Drivers and rods under the present tendon loads.
        let tensions = self
            .tendons
            .proximal_tensions(self.tendon_ends, &self.tendon_params);
        self.drives
            .step(dt, tensions, inv_ratio, &self.motor_params);
        self.tendon_ends = self.drives.tendon_ends(inv_ratio);
        // 2. Tendon friction nodes and 3. the bending section's moment balance, solved together
        // for the new proximal ends: every `quasi_static_every` substeps, over the time since
        // the last solve (the drag is implicit in that step).
        self.qs_count += 1;
        self.qs_elapsed += dt;
        if self.qs_count >= self.qs_every {
            let h = self.qs_elapsed;
            self.qs_count = 0;
            self.qs_elapsed = 0.0;
            self.update_world(self.time);
            self.fan_lock();
            self.drift.track(self.tendon_ends);
            self.solve_quasi_static(h);
        }
        self.time += dt;
        self.substeps += 1;
        // 4. Tracker.
        if self.time + 1e-12 >= self.tracker.next_due() {
            let pose = self.tip_pose();
            self.tracker.observe(self.time, &pose);
        }
    }

    /// The oldest tracker sample not yet collected (the tracker runs at `tracker.rate_hz`
    /// and keeps up to [`tracker::QUEUE_CAPACITY`] samples).
    pub fn tracker_sample(&mut self) -> Option<TrackerSample> {
        self.tracker.pop().map(|(s, _)| s)
    }

    /// Like [`Self::tracker_sample`], with the noiseless pose the sample measured (for tests
    /// and evaluation of the tracker itself, never for control).
    pub fn tracker_sample_with_truth(&mut self) -> Option<(TrackerSample, TipPose)> {
        self.tracker.pop()
    }

    /// Tracker samples dropped because nobody collected them.
    pub fn tracker_dropped(&self) -> u64 {
        self.tracker.dropped()
    }

    /// True mean curvature `[kx, ky]` of the bending section (1/m): the bend that shortens
    /// tendon `i`'s path by `L d_i . q` (its curvature varies along the section under gravity
    /// and lumen friction; see [`catheter`]).
    pub fn curvature(&self) -> [f64; 2] {
        self.bending.mean_curvature()
    }

    /// True per-axis bending angles `[ap, rl]` (rad) of the tip, as the EM sensor sees them:
    /// its tangent read as one constant-curvature bend ([`TipPose::angles`]).
    pub fn bending_angles(&self) -> [f64; 2] {
        self.tip_pose().angles()
    }

    /// True tip pose (noiseless), in the frame of the bending section's base.
    pub fn tip_pose(&self) -> TipPose {
        self.bending.tip_pose()
    }

    /// The bending section's state (segment curvatures, lumen friction, compression).
    pub fn bending(&self) -> &Bending {
        &self.bending
    }

    /// True rod positions (m), unquantised.
    pub fn rod_positions(&self) -> [f64; TENDONS] {
        self.drives.positions().to_array()
    }

    /// True rod velocities (m/s).
    pub fn rod_velocities(&self) -> [f64; TENDONS] {
        self.drives.v.to_array()
    }

    /// Forces the drivers apply (N), noiseless.
    pub fn driver_forces(&self) -> [f64; TENDONS] {
        self.drives.force.to_array()
    }

    /// Whether each rod is magnetically latched to its anchor.
    pub fn latched(&self) -> [bool; TENDONS] {
        self.drives.latched.to_array()
    }

    /// Rod positions (m) of magnetic contact (truth).
    pub fn contact_positions(&self) -> [f64; TENDONS] {
        self.drives.contact.to_array()
    }

    /// Tension of each tendon's proximal segment (N): what the spool carries.
    pub fn proximal_tensions(&self) -> [f64; TENDONS] {
        let u0 = Lanes::new(self.tendon_proximal_displacements());
        self.tendons
            .proximal_tensions(u0, &self.tendon_params)
            .to_array()
    }

    /// Tension of each tendon's distal segment (N): what pulls on the bending section.
    pub fn distal_tensions(&self) -> [f64; TENDONS] {
        self.tendons
            .distal_tensions(self.bending.tendon_ends(), &self.tendon_params)
            .to_array()
    }

    /// Every segment's tension (N) of tendon `i`, proximal first (`None` past the last
    /// tendon).
    pub fn segment_tensions(&self, i: usize) -> Option<Vec<f64>> {
        let u0 = self.drives.tendon_end(i, self.ratio)?;
        let w = self.bending.tendon_ends().get(i)?;
        Some(self.tendons.segment_tensions(i, u0, w, &self.tendon_params))
    }

    /// Friction-node displacements (m) of tendon `i`, proximal first (`None` past the last
    /// tendon).
    pub fn tendon_nodes(&self, i: usize) -> Option<Vec<f64>> {
        (i < TENDONS).then(|| self.tendons.nodes(i))
    }

    /// Tendon displacements at the spool (m of tendon): `(x - contact) / ratio` once latched.
    pub fn tendon_proximal_displacements(&self) -> [f64; TENDONS] {
        std::array::from_fn(|i| self.drives.tendon_end(i, self.ratio).unwrap_or(0.0))
    }

    /// Enables or disables every driver; a disabled driver holds no force.
    pub fn set_enabled_all(&mut self, enabled: bool) {
        self.drives.set_enabled(enabled, &self.motor_params);
    }

    /// New position setpoints (m along the stroke) for the drivers' position loops.
    pub fn set_setpoints(&mut self, setpoints: &[f64; TENDONS]) {
        self.drives.set_setpoints(setpoints, &self.motor_params);
    }

    /// The drivers' force estimates (N): the applied force plus Gaussian noise of
    /// `motors.force_noise_n`. The noise of substep `n` is drawn from a generator seeded with
    /// `(motors.noise_seed, n)`, so a reading is a pure function of the plant's state (two
    /// reads in one substep agree) and costs nothing unless read.
    pub fn force_readings(&self) -> [f64; TENDONS] {
        let mut out = self.driver_forces();
        if self.force_noise > 0.0 {
            let key = self
                .noise_seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .rotate_left(29)
                ^ self.substeps;
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(key);
            for o in out.iter_mut() {
                let n: f64 = rng.sample(StandardNormal);
                *o += self.force_noise * n;
            }
        }
        out
    }

    /// The encoders' rod positions (m along the stroke), as the drivers and the board read them.
    pub fn encoder_positions(&self) -> [f64; TENDONS] {
        self.drives.encoder(&self.motor_params).to_array()
    }
}

fn lane(v: &[f64; TENDONS], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}
