//! Site distributions (issue 22): seeded draws are valid instances of their site, replay by
//! seed, round-trip through TOML, and a malformed distribution is refused naming its key.

use std::process::Command;

use sixdma_core::scenario::Scenario;
use sixdma_host::scenario::file::{DEFAULT_TOML, ScenarioFile};
use sixdma_host::scenario::site::{draw, render_instance};

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn draws_are_valid_instances_inside_the_distribution() {
    let site = ScenarioFile::default_file();
    let d = site.distribution.clone().expect("the shipped default is a site");
    let inside = |v: f64, r: &[f64; 2]| r[0] <= v && v <= r[1];
    let mut powers = Vec::new();
    for seed in 0..40 {
        let x = draw(&site, seed).unwrap();
        let i = &x.instance;
        assert!(i.distribution.is_none());
        let s = i.to_scenario().unwrap();
        // Sensing feasible at the drawn P_max (draws that are not are refused).
        assert!(sixdma_host::scenario::feasibility::check(&s).unwrap().feasible, "seed {seed}");
        let m = &d.missions;
        for (a, b) in i.uav.start_m.iter().zip(i.uav.end_m.iter()) {
            for p in [a, b] {
                assert!(inside(p[0], &m.x_m) && inside(p[1], &m.y_m) && inside(p[2], &m.altitude_m), "seed {seed}: {p:?}");
            }
            assert!(inside(dist(a, b), &m.length_m), "seed {seed}: length {}", dist(a, b));
        }
        for list in [&i.uav.start_m, &i.uav.end_m] {
            for (k, a) in list.iter().enumerate() {
                for b in &list[k + 1..] {
                    assert!(dist(a, b) >= m.spacing_m_min, "seed {seed}");
                }
            }
        }
        for t in &i.targets.positions_m {
            assert!(inside(t[0], &d.targets.x_m) && inside(t[1], &d.targets.y_m) && inside(t[2], &d.targets.altitude_m));
        }
        assert!(inside(i.radio.tx_power_mw_max, &d.tx_power_mw_max));
        assert!(inside(i.uav.start_jitter_m, &d.start_jitter_m));
        powers.push(i.radio.tx_power_mw_max);
    }
    // The draws vary (not one instance forty times).
    powers.sort_by(f64::total_cmp);
    powers.dedup();
    assert!(powers.len() > 30, "{powers:?}");
}

#[test]
fn a_seed_replays_its_instance_and_the_toml_round_trips() {
    let site = ScenarioFile::default_file();
    let a = draw(&site, 7_000_000).unwrap();
    let b = draw(&site, 7_000_000).unwrap();
    assert_eq!(a.instance, b.instance);
    assert_ne!(a.instance, draw(&site, 7_000_001).unwrap().instance);
    let text = render_instance(&a, "test").unwrap();
    let back = ScenarioFile::parse(&text).unwrap();
    assert_eq!(back, a.instance);
    assert_eq!(back.to_scenario().unwrap(), a.instance.to_scenario().unwrap());
    // The nominal instance is the file without its table: the fixed-point commands are unchanged.
    let mut nominal = site.clone();
    nominal.distribution = None;
    assert_eq!(nominal.to_scenario().unwrap(), site.to_scenario().unwrap());
}

/// The shipped default with one line of its `[distribution]` replaced.
fn with(old: &str, new: &str) -> String {
    let at = DEFAULT_TOML.find("[distribution]").unwrap();
    let (head, tail) = DEFAULT_TOML.split_at(at);
    assert!(tail.contains(old), "{old}");
    format!("{head}{}", tail.replacen(old, new, 1))
}

#[test]
fn malformed_distributions_are_refused_naming_the_key() {
    for (old, new, key) in [
        ("x_m = [-220.0, 220.0]", "x_m = [120.0, -120.0]", "distribution.missions.x_m"),
        ("length_m = [250.0, 450.0]", "length_m = [450.0, 250.0]", "distribution.missions.length_m"),
        ("length_m = [250.0, 450.0]", "length_m = [250.0, nan]", "distribution.missions.length_m"),
        ("tx_power_mw_max = [10.0, 50.0]", "tx_power_mw_max = [0.0, 50.0]", "distribution.tx_power_mw_max"),
        ("altitude_m = [210.0, 222.0]", "altitude_m = [190.0, 222.0]", "distribution.targets"),
        ("spacing_m_min = 40.0", "spacing_m_min = 20.0", "distribution.missions.spacing_m_min"),
        ("x_m = [-220.0, 220.0]", "x_m = [-245.0, 245.0]", "distribution.missions.x_m"),
        ("length_m = [250.0, 450.0]", "length_m = [250.0, 380.0]", "distribution.missions.length_m"),
        ("start_jitter_m = [0.0, 10.0]", "start_jitter_m = [0.0, 5.0]", "distribution.start_jitter_m"),
    ] {
        let err = ScenarioFile::parse(&with(old, new)).unwrap_err();
        assert!(err.contains(&format!("`{key}")), "{new}: {err}");
    }
    let err = ScenarioFile::parse(&with("spacing_m_min = 40.0", "spacing_m_min = 40.0\nspread = 1.0")).unwrap_err();
    assert!(err.contains("spread"), "{err}");
}

#[test]
fn the_command_prints_an_instance_and_refuses_bad_input_with_status_2() {
    let bin = env!("CARGO_BIN_EXE_sixdma");
    let out = Command::new(bin).args(["scenario", "draw", "--seed", "3"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let expected = draw(&ScenarioFile::default_file(), 3).unwrap().instance;
    assert_eq!(ScenarioFile::parse(&text).unwrap(), expected);
    let dir = std::env::temp_dir().join(format!("sixdma-site-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, with("length_m = [250.0, 450.0]", "length_m = [450.0, 250.0]")).unwrap();
    let out = Command::new(bin).args(["scenario", "draw"]).arg(&bad).args(["--seed", "3"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("distribution.missions.length_m"));
    // A fixed instance has nothing to draw; `eval --draws` needs a site.
    let fixed = dir.join("fixed.toml");
    std::fs::write(&fixed, &text).unwrap();
    let out = Command::new(bin).args(["scenario", "draw"]).arg(&fixed).args(["--seed", "3"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = Command::new(bin).args(["eval"]).arg(dir.join("no-run")).args(["--draws", "0"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--draws"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shipped default with its `uav.hover_layout_m` line replaced.
fn with_layout(new: &str) -> String {
    let line = DEFAULT_TOML.lines().find(|l| l.starts_with("hover_layout_m = ")).expect("the shipped site has a layout");
    DEFAULT_TOML.replacen(line, new, 1)
}

#[test]
fn the_site_layout_is_parsed_kept_in_every_draw_and_malformed_ones_are_refused() {
    let site = ScenarioFile::default_file();
    let nominal = site.to_scenario().unwrap();
    assert_eq!(nominal.hover_layout_m, sixdma_core::scenario::Scenario::paper_default().hover_layout_m);
    // A site property: every draw keeps it.
    for seed in [3u64, 4] {
        assert_eq!(draw(&site, seed).unwrap().instance.to_scenario().unwrap().hover_layout_m, nominal.hover_layout_m);
    }
    // A file without the line has no layout.
    let line = DEFAULT_TOML.lines().find(|l| l.starts_with("hover_layout_m = ")).unwrap();
    let without = DEFAULT_TOML.replacen(line, "", 1);
    assert_eq!(ScenarioFile::parse(&without).unwrap().to_scenario().unwrap().hover_layout_m, None);
    for bad in [
        "hover_layout_m = [[0.0, 3.0, 220.0], [0.0, -3.0, 220.0], [3.0, 0.0, 220.0]]",
        "hover_layout_m = [[0.0, 3.0, 220.0], [0.0, -3.0, 220.0], [3.0, 0.0, 220.0], [3.0, 1.0, 220.0]]",
        "hover_layout_m = [[0.0, 3.0, 220.0], [0.0, -3.0, 220.0], [3.0, 0.0, 220.0], [-3.0, 0.0, 320.0]]",
        "hover_layout_m = [[0.0, 3.0, 220.0], [0.0, -3.0, 220.0], [3.0, 0.0, 220.0], [-3.0, 0.0, nan]]",
    ] {
        let err = ScenarioFile::parse(&with_layout(bad)).and_then(|f| f.to_scenario()).unwrap_err();
        assert!(err.contains("uav.hover_layout_m"), "{bad}: {err}");
    }
}

#[test]
fn the_layout_command_prints_a_line_the_file_takes() {
    let bin = env!("CARGO_BIN_EXE_sixdma");
    let out = Command::new(bin).args(["scenario", "layout", "--draws", "2"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let line = text.lines().find(|l| l.starts_with("hover_layout_m = ")).expect("a layout line");
    let parsed = ScenarioFile::parse(&with_layout(line)).unwrap().to_scenario().unwrap();
    assert!(parsed.hover_layout_m.is_some());
    // A fixed instance has no draws to search over.
    let dir = std::env::temp_dir().join(format!("sixdma-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fixed = dir.join("fixed.toml");
    std::fs::write(&fixed, render_instance(&draw(&ScenarioFile::default_file(), 5).unwrap(), "test").unwrap()).unwrap();
    let out = Command::new(bin).args(["scenario", "layout"]).arg(&fixed).args(["--draws", "2"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--draws"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_nominal_share_plays_the_nominal_instance_in_that_share_of_episodes_by_seed() {
    use sixdma_host::learn::teacher::{Missions, nominal_episode};
    let site = ScenarioFile::default_file();
    let nominal = site.to_scenario().unwrap();
    let missions = Missions::site(site.clone(), 0.25).unwrap();
    let seeds = 1u64 << 40..(1u64 << 40) + 400;
    let picked: Vec<u64> = seeds.clone().filter(|s| nominal_episode(*s, 0.25)).collect();
    // About a quarter, chosen by seed (a replay picks the same).
    assert!((70..=130).contains(&picked.len()), "{} of 400", picked.len());
    assert_eq!(picked, seeds.clone().filter(|s| nominal_episode(*s, 0.25)).collect::<Vec<_>>());
    for s in seeds.take(40) {
        let instance = missions.instance(s).unwrap();
        if nominal_episode(s, 0.25) {
            assert_eq!(instance, nominal, "seed {s}");
        } else {
            assert_eq!(instance, draw(&site, s).unwrap().instance.to_scenario().unwrap(), "seed {s}");
        }
    }
    // Off: every episode a draw; none and all are the ends.
    assert!(!(0..100).any(|s| nominal_episode(s, 0.0)));
    assert!((0..100).all(|s| nominal_episode(s, 1.0)));
    // A share outside [0, 1] is refused, naming the key.
    for bad in [-0.1f32, 1.5, f32::NAN] {
        let err = Missions::site(site.clone(), bad).unwrap_err();
        assert!(err.contains("site_nominal_share"), "{bad}: {err}");
    }
}

#[test]
fn nominal_episodes_can_draw_their_p_max_reachable_or_not() {
    use sixdma_host::learn::teacher::{Missions, nominal_episode};
    let site = ScenarioFile::default_file();
    let nominal = site.to_scenario().unwrap();
    let plain = Missions::site(site.clone(), 0.5).unwrap();
    let drawn = Missions::site(site.clone(), 0.5).unwrap().with_nominal_pmax().unwrap();
    let (mut powers, mut unreachable) = (Vec::new(), 0);
    for s in 1u64 << 41..(1u64 << 41) + 200 {
        let (a, b) = (plain.instance(s).unwrap(), drawn.instance(s).unwrap());
        if !nominal_episode(s, 0.5) {
            assert_eq!(a, b, "a draw is the same either way (seed {s})");
            continue;
        }
        assert_eq!(a, nominal);
        // The nominal missions at the seed's P_max, in the site's range, the same on a replay.
        let p_w = b.limits.tx_power_w_max;
        assert!((0.010..=0.050).contains(&p_w), "seed {s}: {p_w}");
        assert_eq!(Scenario { limits: nominal.limits, ..b }, nominal);
        assert_eq!(drawn.instance(s).unwrap(), b);
        powers.push(p_w);
        unreachable += (!sixdma_host::scenario::feasibility::check(&b).unwrap().feasible) as u32;
    }
    assert!(powers.len() > 60 && powers.iter().any(|p| *p != powers[0]), "{powers:?}");
    // Some are where Γ_min is out of reach: what the site's redrawn draws never are.
    assert!(unreachable > 0);
    // Without a share there are no nominal episodes to draw for.
    assert!(Missions::site(site, 0.0).unwrap().with_nominal_pmax().unwrap_err().contains("site_nominal_pmax"));
}
