//! The simulated plant: the world the firmware cannot see.
//!
//! ```text
//! drivers (cascade position loops) -> rods -> magnets -> 3:1 spools
//!   -> elastic tendons with slack, in sheaths with stick-slip friction (hysteresis)
//!   -> bending section (its own statics, pieces of constant curvature) -> tip pose
//!   -> EM tracker (noisy, 40 Hz; a separate device)
//! ```
//!
//! [`Plant::step`] advances one substep (at least 10 kHz): each driver computes its force from
//! the encoder, each rod moves under driver force, tendon load and magnet attraction, each
//! tendon's friction nodes relax to their stick-slip equilibrium (one Gauss-Seidel sweep), the
//! bending section solves its statics, and the tracker samples when due.
//!
//! The firmware reaches the plant only through the drivers' commands and readings
//! ([`Plant::set_enabled_all`], [`Plant::set_setpoints`], [`Plant::encoder_positions`],
//! [`Plant::force_readings`]); the tracker and the truth accessors are for the host,
//! evaluation and tests.
//!
//! Every value comes from a [`PlantConfig`] (a TOML file, see [`default_toml`]).

pub mod catheter;
pub mod config;
pub mod lanes;
pub mod motor;
pub mod tendon;
pub mod tracker;

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

pub use catheter::TipPose;
use catheter::{Bending, Section};
pub use config::{InvalidValue, PlantConfig, PlantConfigError, TENDONS, default_toml};
use lanes::Lanes;
use motor::{Drives, MotorParams};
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
}

impl Default for Plant {
    /// The default plant ([`PlantConfig::default`], which is valid: tested).
    fn default() -> Self {
        Self::build(PlantConfig::default())
    }
}

impl Plant {
    /// Validates `config` and builds the plant at rest: rods retracted at 0, drivers
    /// disabled, tendons unloaded (slack), bending section straight, time 0.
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
        let n = t.friction_nodes.max(1);
        let nf = f64::from(n);
        let tendon_params = TendonParams {
            k: Lanes::new(std::array::from_fn(|i| {
                (nf + 1.0) * lane(&t.axial_stiffness_n, i) / lane(&t.length_m, i)
            })),
            slack: Lanes::new(t.slack_mm.map(|v| v * 1e-3)),
            a: Lanes::new(std::array::from_fn(|i| {
                0.5 * lane(&sh.friction_coefficient, i) * lane(&sh.wrap_angle_deg, i).to_radians()
                    / nf
            })),
            f: Lanes::new(sh.coulomb_n.map(|v| v / nf)),
            cv: Lanes::new(sh.viscous_n_s_per_m.map(|v| v / nf)),
        };
        let tendons = Tendons::new(n as usize);
        let bending = Bending::new(
            Section::from_config(&config.catheter),
            tendon_params.k,
            t.axial_stiffness_n,
        );
        let tr = &config.tracker;
        let tracker = Tracker::new(
            tr.rate_hz,
            tr.position_rms_mm * 1e-3,
            tr.orientation_rms_deg.to_radians(),
            tr.seed,
        );
        Self {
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
            config,
        }
    }

    /// The configuration the plant was built from.
    pub fn config(&self) -> &PlantConfig {
        &self.config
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
        // 2. Tendon friction nodes relax given the new proximal and present distal ends, and
        // 3. the bending section's moment balance: every `quasi_static_every` substeps, over
        // the time since the last solve (the drag is implicit in that step).
        self.qs_count += 1;
        self.qs_elapsed += dt;
        if self.qs_count >= self.qs_every {
            let h = self.qs_elapsed;
            self.qs_count = 0;
            self.qs_elapsed = 0.0;
            let ends = self.bending.tendon_ends();
            self.tendons
                .relax(self.tendon_ends, ends, h, &self.tendon_params);
            self.bending.solve(self.tendons.last_nodes());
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
