//! Speed tables: what each protocol speed step means in degrees a second on one camera model,
//! and how its position units convert to degrees.
//!
//! A control law asks for any rate; a PTZ camera moves at one of a few dozen speed steps. The
//! table gives the speed of each step (from the camera's manual), and [`AxisTable::quantize`]
//! picks the step nearest the asked rate, so the rate actually applied is known and can be
//! reported to the law. Tables ship for documented models (`speed-tables/*.toml` in this
//! crate); a TOML file of the same form describes another camera.

use serde::Deserialize;

use crate::error::{PtzError, Result};

/// The protocol a table is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum TableProtocol {
    /// VISCA (speed bytes in Pan-tiltDrive; signed 16-bit positions).
    #[serde(rename = "visca")]
    Visca,
    /// Pelco-D (speed bytes 00–3F, turbo; positions in hundredths of a degree).
    #[serde(rename = "pelco-d")]
    PelcoD,
}

/// One axis of a table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisTable {
    /// The speed byte of the first entry of `degrees_per_second`.
    pub first_step: u8,
    /// The speed of each step from `first_step` on, degrees a second, increasing.
    pub degrees_per_second: Vec<f64>,
    /// The speed of turbo (Pelco-D pan `FF`), if the camera has it.
    #[serde(default)]
    pub turbo_degrees_per_second: Option<f64>,
    /// Position units a degree (negative when the camera counts the other way).
    pub units_per_degree: f64,
    /// The mechanical limits, degrees (the camera's own angle convention).
    pub min_degrees: f64,
    /// See `min_degrees`.
    pub max_degrees: f64,
}

/// What the axis should do for one asked rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisSpeed {
    /// −1, 0 (stopped) or +1, in the camera's angle convention.
    pub direction: i8,
    /// The speed byte to send (meaningless when `direction` is 0).
    pub step: u8,
    /// Whether `step` is the turbo byte.
    pub turbo: bool,
    /// The rate that the step gives, degrees a second, signed.
    pub degrees_per_second: f64,
}

impl AxisTable {
    /// The fastest speed, degrees a second (turbo included).
    pub fn max_speed(&self) -> f64 {
        let top = self.degrees_per_second.last().copied().unwrap_or(0.0);
        self.turbo_degrees_per_second.map_or(top, |t| t.max(top))
    }

    /// The speed of a step, or `None` for a byte outside the table.
    pub fn speed_of(&self, step: u8) -> Option<f64> {
        let i = step.checked_sub(self.first_step)?;
        self.degrees_per_second.get(usize::from(i)).copied()
    }

    /// The step whose speed is nearest `|rate|` (degrees a second), with its sign. A rate
    /// nearer zero than the slowest step's speed stops the axis: speeds below half the
    /// slowest step round to stop.
    pub fn quantize(&self, rate: f64) -> AxisSpeed {
        let stopped =
            AxisSpeed { direction: 0, step: self.first_step, turbo: false, degrees_per_second: 0.0 };
        let magnitude = rate.abs();
        if !magnitude.is_finite()
            || self.degrees_per_second.is_empty()
            || magnitude < 0.5 * self.degrees_per_second[0]
        {
            return stopped;
        }
        let direction = if rate > 0.0 { 1 } else { -1 };
        let (mut best, mut best_err) = (0usize, f64::INFINITY);
        for (i, s) in self.degrees_per_second.iter().enumerate() {
            let err = (s - magnitude).abs();
            if err < best_err {
                best = i;
                best_err = err;
            }
        }
        if let Some(turbo) = self.turbo_degrees_per_second {
            if (turbo - magnitude).abs() < best_err {
                return AxisSpeed {
                    direction,
                    step: crate::pelco::TURBO,
                    turbo: true,
                    degrees_per_second: f64::from(direction) * turbo,
                };
            }
        }
        AxisSpeed {
            direction,
            step: self.first_step + best as u8,
            turbo: false,
            degrees_per_second: f64::from(direction) * self.degrees_per_second[best],
        }
    }

    /// Degrees to position units, rounded.
    pub fn to_units(&self, degrees: f64) -> f64 {
        (degrees * self.units_per_degree).round()
    }

    /// Position units to degrees.
    pub fn to_degrees(&self, units: f64) -> f64 {
        units / self.units_per_degree
    }

    fn check(&self, name: &str, axis: &str) -> Result<()> {
        let bad = |detail: String| PtzError::SpeedTable {
            name: name.to_string(),
            detail: format!("{axis}: {detail}"),
        };
        let s = &self.degrees_per_second;
        if s.is_empty() || s.len() > 128 {
            return Err(bad(format!("degrees_per_second has {} entries (1..=128 allowed)", s.len())));
        }
        if usize::from(self.first_step) + s.len() > 256 {
            return Err(bad("first_step + the number of steps passes 255".into()));
        }
        if s.iter().any(|v| !v.is_finite() || *v <= 0.0) || s.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad("degrees_per_second must be finite, positive and increasing".into()));
        }
        if let Some(t) = self.turbo_degrees_per_second {
            if !t.is_finite() || t <= 0.0 {
                return Err(bad(format!("turbo_degrees_per_second = {t} is not a positive number")));
            }
        }
        if !self.units_per_degree.is_finite() || self.units_per_degree == 0.0 {
            return Err(bad(format!(
                "units_per_degree = {} must be finite and non-zero",
                self.units_per_degree
            )));
        }
        if !(self.min_degrees.is_finite()
            && self.max_degrees.is_finite()
            && self.min_degrees < self.max_degrees)
        {
            return Err(bad(format!(
                "limits [{}, {}] must be finite with min < max",
                self.min_degrees, self.max_degrees
            )));
        }
        Ok(())
    }
}

/// A camera model's speed table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedTable {
    /// The table's name (`sony-evi-d100`).
    pub name: String,
    /// The protocol its steps are for.
    pub protocol: TableProtocol,
    /// Where the numbers come from (manual, page).
    pub source: String,
    /// The pan axis.
    pub pan: AxisTable,
    /// The tilt axis.
    pub tilt: AxisTable,
}

/// The tables that ship with the crate: `(name, TOML text)`.
pub const BUILTIN_TABLES: &[(&str, &str)] = &[
    ("sony-evi-d100", include_str!("../speed-tables/sony-evi-d100.toml")),
    ("telycam-tlc-700-s", include_str!("../speed-tables/telycam-tlc-700-s.toml")),
    ("pelco-d-linear-60", include_str!("../speed-tables/pelco-d-linear-60.toml")),
    ("emulated-triangle-visca", include_str!("../speed-tables/emulated-triangle-visca.toml")),
    ("emulated-triangle-pelco-d", include_str!("../speed-tables/emulated-triangle-pelco-d.toml")),
];

impl SpeedTable {
    /// Parses and checks a table's TOML text; `name` names it in errors.
    pub fn from_toml(name: &str, text: &str) -> Result<Self> {
        let table: SpeedTable = toml::from_str(text)
            .map_err(|e| PtzError::SpeedTable { name: name.to_string(), detail: e.to_string() })?;
        table.pan.check(name, "pan")?;
        table.tilt.check(name, "tilt")?;
        if table.tilt.turbo_degrees_per_second.is_some() {
            return Err(PtzError::SpeedTable {
                name: name.to_string(),
                detail: "tilt: turbo exists for pan only (Pelco-D pan speed FFh)".into(),
            });
        }
        if table.protocol == TableProtocol::Visca && table.pan.turbo_degrees_per_second.is_some() {
            return Err(PtzError::SpeedTable {
                name: name.to_string(),
                detail: "VISCA has no turbo speed".into(),
            });
        }
        Ok(table)
    }

    /// A built-in table by name, or a TOML file by path.
    pub fn load(name_or_file: &str) -> Result<Self> {
        if let Some((name, text)) = BUILTIN_TABLES.iter().find(|(n, _)| *n == name_or_file) {
            return Self::from_toml(name, text);
        }
        let text = std::fs::read_to_string(name_or_file).map_err(|e| PtzError::SpeedTable {
            name: name_or_file.to_string(),
            detail: format!(
                "neither a built-in table ({}) nor a readable file: {e}",
                BUILTIN_TABLES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
            ),
        })?;
        Self::from_toml(name_or_file, &text)
    }

    /// The default table of a protocol (`sony-evi-d100` for VISCA, `pelco-d-linear-60`).
    pub fn default_for(protocol: TableProtocol) -> Self {
        let name = match protocol {
            TableProtocol::Visca => "sony-evi-d100",
            TableProtocol::PelcoD => "pelco-d-linear-60",
        };
        // The built-in tables are checked by this crate's tests, so this cannot fail.
        Self::load(name).unwrap_or_else(|e| unreachable!("built-in table {name}: {e}"))
    }
}
