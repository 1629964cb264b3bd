//! The catheter: the plant's detachable front portion.
//!
//! The robot is separable: the back portion (four motors with their rods and magnets, the
//! spools, the tracker) is reused, the front portion (the catheter with its tendon anchors,
//! tendons, sheaths, shaft, bending section and fan lock) is single-use. In the plant file the
//! front portion is `[front]` (its id), `motors.contact_gap_mm` (where its anchors sit),
//! `[tendons]` (slack, stiffness), `[sheath]` (friction), `[shaft]`, `[drift]` and
//! `[catheter]` (the bending section); a catheter file ([`FrontConfig::from_toml_str`]) holds
//! only those.
//!
//! The fan lock holds the anchors while no rod holds them: a rod retracted to within
//! [`FAN_LOCK_M`] of the retracted end leaves its anchor there (the magnets part), and the
//! catheter can be detached or attached only while every rod is that far back (attaching
//! with a rod forward is refused, as the fan lock would be).

use std::path::Path;

use super::config::{
    CatheterConfig, DriftConfig, FrontSection, InvalidValue, PlantConfig, PlantConfigError,
    ShaftConfig, SheathConfig, TENDONS, TendonConfig,
};

/// A rod within this distance (m) of its retracted end is in the fan lock: its anchor stays
/// there, parted from the magnet. It lies below the least travel of a knob-drive rod paying
/// out a tendon over the full envelope (10 mm less than the contact gap, >= 1.6 mm with the
/// default gaps).
pub const FAN_LOCK_M: f64 = 0.5e-3;

/// Top-level keys a catheter file may hold (and, under `[motors]`, only `contact_gap_mm`).
const FRONT_SECTIONS: [&str; 6] = ["front", "tendons", "sheath", "shaft", "drift", "catheter"];

/// One catheter's values: everything of the plant that comes with the front portion.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontConfig {
    /// Its identity.
    pub front: FrontSection,
    /// Travel (mm) from the retracted rod to each of its anchors.
    pub contact_gap_mm: [f64; TENDONS],
    /// Its tendons.
    pub tendons: TendonConfig,
    /// Its tendon-sheath friction.
    pub sheath: SheathConfig,
    /// Its proximal shaft.
    pub shaft: ShaftConfig,
    /// Its drifts.
    pub drift: DriftConfig,
    /// Its bending section.
    pub catheter: CatheterConfig,
}

impl FrontConfig {
    /// The front portion of `plant`.
    pub fn of(plant: &PlantConfig) -> Self {
        Self {
            front: plant.front,
            contact_gap_mm: plant.motors.contact_gap_mm,
            tendons: plant.tendons.clone(),
            sheath: plant.sheath.clone(),
            shaft: plant.shaft.clone(),
            drift: plant.drift.clone(),
            catheter: plant.catheter.clone(),
        }
    }

    /// `plant` with this front portion in place of its own.
    pub fn on(&self, plant: &PlantConfig) -> PlantConfig {
        let mut p = plant.clone();
        p.front = self.front;
        p.motors.contact_gap_mm = self.contact_gap_mm;
        p.tendons = self.tendons.clone();
        p.sheath = self.sheath.clone();
        p.shaft = self.shaft.clone();
        p.drift = self.drift.clone();
        p.catheter = self.catheter.clone();
        p
    }

    /// The catheter's id, if it has one.
    pub fn id(&self) -> Option<u32> {
        self.front.id
    }

    /// Parses a catheter file's text (`file` names it in error messages): the front
    /// portion's sections only, every key checked as in a plant file (omitted keys take the
    /// default plant's values). A back-portion key is refused by name.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, PlantConfigError> {
        let parse = |message: String| PlantConfigError::Parse {
            file: file.to_owned(),
            message,
        };
        let table: toml::Table =
            toml::from_str(text).map_err(|e| parse(e.to_string().trim_end().to_owned()))?;
        for (key, value) in &table {
            let allowed = FRONT_SECTIONS.contains(&key.as_str())
                || (key == "motors"
                    && value
                        .as_table()
                        .is_some_and(|t| t.keys().all(|k| k == "contact_gap_mm")));
            if !allowed {
                return Err(parse(format!(
                    "`{key}`: a catheter file holds only the front portion ([front], \
                     motors.contact_gap_mm, [tendons], [sheath], [shaft], [drift], [catheter]); \
                     the back portion is the board's plant file"
                )));
            }
        }
        let plant = PlantConfig::from_toml_str(text, file)?;
        Ok(Self::of(&plant))
    }

    /// Reads and parses a catheter file.
    pub fn load(path: &Path) -> Result<Self, PlantConfigError> {
        let (text, file) = super::config::read_file(path)?;
        Self::from_toml_str(&text, &file)
    }
}

/// Why the plant refused to detach or attach a catheter. Nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttachError {
    /// A catheter is attached already.
    #[error("a catheter is attached already: detach it first")]
    Occupied,
    /// No catheter is attached.
    #[error("no catheter is attached")]
    Empty,
    /// A rod is further forward than the fan lock (it may hold its anchor).
    #[error(
        "rod {motor} is {pos_mm:.3} mm forward, beyond the fan lock at {lock_mm} mm: retract \
         the rods first (Release)"
    )]
    RodForward {
        /// Motor index.
        motor: usize,
        /// Its position (mm).
        pos_mm: f64,
        /// The fan lock's reach (mm).
        lock_mm: f64,
    },
    /// The catheter's values do not fit the plant.
    #[error("catheter: {0}")]
    Config(#[from] InvalidValue),
}

/// Which rod, if any, is further forward than the fan lock, given the rods at `x` (m).
pub(super) fn rod_forward(x: &[f64; TENDONS]) -> Result<(), AttachError> {
    match x.iter().position(|&p| p > FAN_LOCK_M) {
        Some(motor) => Err(AttachError::RodForward {
            motor,
            pos_mm: x.get(motor).copied().unwrap_or(0.0) * 1e3,
            lock_mm: FAN_LOCK_M * 1e3,
        }),
        None => Ok(()),
    }
}
