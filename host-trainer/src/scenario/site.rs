//! Site distributions (issue 22): a scenario file's optional `[distribution]` table says what
//! varies per episode at an installed site (missions, targets, P_max, start jitter); the rest of
//! the file is the site and, with its fixed values, the nominal instance. A seeded draw is an
//! instance: a plain scenario file that every command takes (`sixdma scenario draw`).
//!
//! A draw that breaks a constraint of the instance (spacing, an end point out of the region, the
//! sensing constraint infeasible at the drawn P_max) is redrawn, and every draw reports how many
//! tries it took, so a report can say how often that happens.

use rand_core::RngCore;
use sixdma_core::rng::SplitMix64;

use crate::scenario::file::ScenarioFile;

// The `[distribution]` table's types are the file's schema (crate::scenario::file); their
// validation and the draws are here.
pub use crate::scenario::file::{DistributionSection, MissionsDistribution, TargetZone};

/// Tries before a draw gives up (a valid distribution needs a handful; the shipped one, a few).
const DRAW_TRIES: u32 = 1_000;
/// Tries for one UAV's mission inside one draw.
const MISSION_TRIES: u32 = 1_000;
/// Separates the draw generator's stream from the environment's episode seeds.
const DRAW_SALT: u64 = 0x5349_5445_5f44_5241; // "SITE_DRA"

/// An instance drawn from a site, and what it took.
#[derive(Debug, Clone)]
pub struct Draw {
    pub seed: u64,
    /// The instance: the site's file with the drawn values and no `[distribution]`.
    pub instance: ScenarioFile,
    /// Draws refused before this one (constraint or sensing infeasible).
    pub redraws: u32,
}

fn err(key: &str, reason: impl core::fmt::Display) -> String {
    format!("invalid scenario: `distribution.{key}` {reason}")
}

fn range(r: &[f64; 2], key: &str) -> Result<(), String> {
    if !r.iter().all(|v| v.is_finite()) {
        return Err(err(key, "must be finite numbers"));
    }
    if r[0] > r[1] {
        return Err(err(key, format!("is empty: its minimum {} lies above its maximum {}", r[0], r[1])));
    }
    Ok(())
}

fn within(r: &[f64; 2], outer: &[f64; 2], margin: f64, key: &str, outer_key: &str) -> Result<(), String> {
    if r[0] < outer[0] + margin || r[1] > outer[1] - margin {
        return Err(err(
            key,
            format!(
                "must lie inside `{outer_key}` {outer:?} with a margin of {margin} m (the start jitter at most), so every jittered start stays in the flight area"
            ),
        ));
    }
    Ok(())
}

fn inside(v: f64, r: &[f64; 2]) -> bool {
    r[0] <= v && v <= r[1]
}

fn uniform(rng: &mut SplitMix64, r: &[f64; 2]) -> f64 {
    let u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    r[0] + (r[1] - r[0]) * u
}

/// Rounds a drawn coordinate to the millimetre, so an instance printed as TOML is the instance
/// played (decimal text round-trips it exactly).
fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl DistributionSection {
    /// Checks the distribution against its site: every range finite and non-empty, the mission
    /// box inside the flight area (with the largest jitter), the target zone in front of the
    /// surface at rest, a spacing that keeps jittered starts apart, and the nominal instance
    /// (the file's fixed values) inside the distribution. Errors name the key.
    pub fn validate(&self, site: &ScenarioFile) -> Result<(), String> {
        let m = &self.missions;
        for (r, key) in [
            (&m.x_m, "missions.x_m"),
            (&m.y_m, "missions.y_m"),
            (&m.altitude_m, "missions.altitude_m"),
            (&m.length_m, "missions.length_m"),
            (&self.targets.x_m, "targets.x_m"),
            (&self.targets.y_m, "targets.y_m"),
            (&self.targets.altitude_m, "targets.altitude_m"),
            (&self.tx_power_mw_max, "tx_power_mw_max"),
            (&self.start_jitter_m, "start_jitter_m"),
        ] {
            range(r, key)?;
        }
        if !(m.length_m[0] > 0.0) {
            return Err(err("missions.length_m", "must be positive"));
        }
        if !(self.tx_power_mw_max[0] > 0.0) {
            return Err(err("tx_power_mw_max", "must be positive"));
        }
        if !(self.start_jitter_m[0] >= 0.0) {
            return Err(err("start_jitter_m", "must not be negative"));
        }
        let jitter = self.start_jitter_m[1];
        within(&m.x_m, &site.area.x_m, jitter, "missions.x_m", "area.x_m")?;
        within(&m.y_m, &site.area.y_m, jitter, "missions.y_m", "area.y_m")?;
        within(&m.altitude_m, &site.area.altitude_m, jitter, "missions.altitude_m", "area.altitude_m")?;
        let jitter_gap = site.uav.spacing_m_min + 2.0 * 3f64.sqrt() * jitter;
        if !(m.spacing_m_min >= jitter_gap) {
            return Err(err(
                "missions.spacing_m_min",
                format!("must be at least d_min + 2√3 · the largest start jitter = {jitter_gap:.2} m, so jittered starts keep d_min"),
            ));
        }
        let reach_m = site.uav.speed_mps_max * site.time.total_s * (site.time.slots as f64 - 1.0) / site.time.slots as f64;
        if m.length_m[1] + 2.0 * 3f64.sqrt() * jitter > reach_m {
            return Err(err(
                "missions.length_m",
                format!("its maximum (with the jitter) exceeds what v_max covers in K − 1 slots, {reach_m:.0} m"),
            ));
        }
        // The zone must be in front of the surface at rest: test its eight corners.
        let rest = site.to_scenario()?.rest_pose;
        let normal = sixdma_core::geometry::normal_of(rest.rotation_rad);
        let z = &self.targets;
        for &x in &z.x_m {
            for &y in &z.y_m {
                for &h in &z.altitude_m {
                    let p = sixdma_core::Vec3::new(x as f32, y as f32, h as f32);
                    if sixdma_core::geometry::front_margin_m(&rest.center_m, &normal, &p) <= 0.0 {
                        return Err(err("targets", format!("zone reaches behind the surface at its rest pose (corner [{x}, {y}, {h}])")));
                    }
                }
            }
        }
        self.contains_nominal(site)
    }

    /// The nominal instance lies inside the distribution (so `--draws` and the fixed-point
    /// commands measure the same site).
    fn contains_nominal(&self, site: &ScenarioFile) -> Result<(), String> {
        let m = &self.missions;
        let u = &site.uav;
        let in_box = |p: &[f64; 3]| inside(p[0], &m.x_m) && inside(p[1], &m.y_m) && inside(p[2], &m.altitude_m);
        if !u.start_m.iter().chain(u.end_m.iter()).all(in_box) {
            return Err(err(
                "missions",
                "does not contain the nominal instance: a `uav.start_m` or `uav.end_m` point lies outside its box",
            ));
        }
        if !u.start_m.iter().zip(u.end_m.iter()).all(|(s, e)| inside(dist(s, e), &m.length_m)) {
            return Err(err("missions.length_m", "does not contain the nominal instance: a nominal mission's length lies outside it"));
        }
        let z = &self.targets;
        if !site.targets.positions_m.iter().all(|t| inside(t[0], &z.x_m) && inside(t[1], &z.y_m) && inside(t[2], &z.altitude_m)) {
            return Err(err("targets", "does not contain the nominal instance: a `targets.positions_m` point lies outside the zone"));
        }
        if !inside(site.radio.tx_power_mw_max, &self.tx_power_mw_max) {
            return Err(err("tx_power_mw_max", "does not contain the nominal `radio.tx_power_mw_max`"));
        }
        if !inside(site.uav.start_jitter_m, &self.start_jitter_m) {
            return Err(err("start_jitter_m", "does not contain the nominal `uav.start_jitter_m`"));
        }
        Ok(())
    }

    /// One candidate instance, or `None` when a UAV's mission found no place.
    fn candidate(&self, site: &ScenarioFile, rng: &mut SplitMix64) -> Option<ScenarioFile> {
        let m = &self.missions;
        let mut starts: Vec<[f64; 3]> = Vec::new();
        let mut ends: Vec<[f64; 3]> = Vec::new();
        for _ in 0..site.uav.start_m.len() {
            let mut placed = false;
            for _ in 0..MISSION_TRIES {
                let s = [mm(uniform(rng, &m.x_m)), mm(uniform(rng, &m.y_m)), mm(uniform(rng, &m.altitude_m))];
                let length = uniform(rng, &m.length_m);
                let heading = uniform(rng, &[0.0, core::f64::consts::TAU]);
                let end_z = mm(uniform(rng, &m.altitude_m));
                let climb = end_z - s[2];
                if climb.abs() > length {
                    continue;
                }
                let level = (length * length - climb * climb).sqrt();
                let e = [mm(s[0] + level * heading.cos()), mm(s[1] + level * heading.sin()), end_z];
                let apart = |p: &[f64; 3], others: &[[f64; 3]]| others.iter().all(|o| dist(p, o) >= m.spacing_m_min);
                // The rounding may move the length by a millimetre: keep it in range.
                if inside(e[0], &m.x_m)
                    && inside(e[1], &m.y_m)
                    && inside(dist(&s, &e), &m.length_m)
                    && apart(&s, &starts)
                    && apart(&e, &ends)
                {
                    starts.push(s);
                    ends.push(e);
                    placed = true;
                    break;
                }
            }
            if !placed {
                return None;
            }
        }
        let z = &self.targets;
        let targets = site
            .targets
            .positions_m
            .iter()
            .map(|_| [mm(uniform(rng, &z.x_m)), mm(uniform(rng, &z.y_m)), mm(uniform(rng, &z.altitude_m))])
            .collect();
        let mut instance = site.clone();
        instance.distribution = None;
        instance.uav.start_m = starts;
        instance.uav.end_m = ends;
        instance.targets.positions_m = targets;
        // P_max to the µW, the jitter to the millimetre.
        instance.radio.tx_power_mw_max = (uniform(rng, &self.tx_power_mw_max) * 1000.0).round() / 1000.0;
        instance.uav.start_jitter_m = mm(uniform(rng, &self.start_jitter_m));
        Some(instance)
    }
}

/// The instance drawn from `site` with `seed`: the same seed gives the same instance, bit for
/// bit. A file without `[distribution]` draws its own fixed instance.
pub fn draw(site: &ScenarioFile, seed: u64) -> Result<Draw, String> {
    let Some(dist) = &site.distribution else {
        return Ok(Draw { seed, instance: site.clone(), redraws: 0 });
    };
    dist.validate(site)?;
    let mut rng = SplitMix64::new(seed ^ DRAW_SALT);
    for redraws in 0..DRAW_TRIES {
        let Some(instance) = dist.candidate(site, &mut rng) else { continue };
        let Ok(scenario) = instance.to_scenario() else { continue };
        // Redrawn when no beams meet Γ_min from the rest pose at the drawn P_max.
        if crate::scenario::feasibility::check(&scenario).is_ok_and(|r| r.feasible) {
            return Ok(Draw { seed, instance, redraws });
        }
    }
    Err(format!("invalid scenario: `distribution` gave no valid instance in {DRAW_TRIES} tries from seed {seed}: widen its ranges"))
}

/// The instance as a scenario file: a header naming the site and seed, then plain TOML.
pub fn render_instance(d: &Draw, source: &str) -> Result<String, String> {
    let body = toml::to_string(&d.instance).map_err(|e| format!("cannot write the instance: {e}"))?;
    Ok(format!(
        "# An instance of {source}, drawn with `sixdma scenario draw --seed {}` ({} refused draws before it).\n# Every command takes it as a scenario file.\n\n{}",
        d.seed,
        d.redraws,
        body.trim_end()
    ))
}
