//! Seeded random fault campaigns (issue 24): the shrinker, the thread count, bad flags, the
//! replay path, and the short campaign CI runs.
use std::process::{Command, Output};

use firmware_sim::campaign::{self, Campaign, Episode, FINDINGS, FIXED_FINDINGS, known_finding, with_loaded};
use firmware_sim::faults::{FaultKind, parse_schedule, schedule_name};

fn sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_firmware-sim")).args(args).output().expect("runs")
}

/// A bug planted behind the test-only hook (a hard violation whenever stale telemetry and a
/// NaN CSI entry are active in the same slot) is shrunk from six faults to the two that
/// overlap.
#[test]
fn the_shrinker_reduces_a_planted_bug_to_two_faults() {
    let mut c = Campaign::new(1, 11);
    c.planted_overlap = Some((FaultKind::TelemetryStale(1).index(), FaultKind::CsiNan(1).index()));
    let mut ep = Episode::draw(c.seed, 0, false, &c.scenario);
    ep.schedule =
        parse_schedule("csi-scale:2@5#3,telemetry-stale:6@10#1,pose-slip:1@20#0,csi-nan:5@12#9,csi-inf:3@30#4,telemetry-dropout:4@40#2")
            .unwrap();
    with_loaded(&c, |loaded| {
        assert!(!campaign::run_episode(loaded, &ep, &[]).failed(), "the instance alone must pass");
        let planted = campaign::run_episode(loaded, &ep, &ep.schedule);
        assert!(planted.failed() && planted.hard_violations >= 4, "{planted:?}");
        let small = campaign::shrink(loaded, &ep);
        assert!(small.len() <= 2, "{}", schedule_name(&small));
        assert!(campaign::run_episode(loaded, &ep, &small).failed(), "{}", schedule_name(&small));
        let kinds: Vec<&str> = small.iter().map(|f| f.kind.label()).collect();
        assert!(kinds.contains(&"telemetry-stale") && kinds.contains(&"csi-nan"), "{kinds:?}");
        // Lengths shrunk too: one slot of each, at the same slot.
        assert!(small.iter().all(|f| f.kind.k() == 1), "{}", schedule_name(&small));
    });
}

/// The summary and every line after it but the timing are the same on 1 and 2 threads.
#[test]
fn the_thread_count_does_not_change_the_result() {
    let run = |jobs: &str| {
        let out = sim(&["campaign", "--campaign", "40", "--campaign-seed", "5", "--jobs", jobs, "--replay-every", "10"]);
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        let kept: Vec<String> = stdout.lines().filter(|l| !l.starts_with("slots:")).map(String::from).collect();
        (out.status.code(), kept)
    };
    let (one, two) = (run("1"), run("2"));
    assert!(one.1[0].starts_with("campaign: 40 episodes, "), "{:?}", one.1);
    assert_eq!(one, two);
}

#[test]
fn bad_campaign_flags_exit_2_and_name_the_flag() {
    for (args, flag) in [
        (&["campaign", "--campaign", "0"][..], "--campaign"),
        (&["campaign", "--campaign", "many"], "--campaign"),
        (&["campaign", "--campaign", "-3"], "--campaign"),
        (&["campaign", "--campaign", "10", "--jobs", "0"], "--jobs"),
        (&["campaign", "--campaign", "10", "--jobs", "two"], "--jobs"),
        (&["campaign", "--campaign", "10", "--campaign-seed", "x"], "--campaign-seed"),
        (&["campaign", "--campaign"], "--campaign"),
        (&["campaign", "--replay-campaign", "7"], "--replay-campaign"),
        (&["campaign", "--replay-campaign", "7:1", "--fault-schedule", "gremlins:3@1"], "--fault-schedule"),
        (&["campaign", "--campaign", "10", "--fault-schedule", "csi-nan:1@1"], "--fault-schedule"),
    ] {
        let out = sim(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.starts_with("firmware-sim: error:") && stderr.contains(flag) && !stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

/// The minimal schedules of the open findings (docs/campaigns.md) replay from the command line
/// and still fail; when one is fixed, this test names it, and its schedule moves to
/// `the_fixed_findings_stay_fixed`. Without faults the same instance passes.
#[test]
fn the_open_findings_replay_from_their_commands() {
    for (episode, schedule, finding) in [
        // Found by `cargo xtask sim --campaign 100000 --campaign-seed 31337` (the random pool
        // of the 32-32 UAV actors), shrunk: one offset after four and three slipped commands.
        (
            "31337:15005",
            "pose-slip:1@1#6665418523850980150,encoder-offset:23@19#10050408747058517000,pose-slip:3@1#3661987110505689409",
            FINDINGS[0],
        ),
        ("31337:55747", "pose-slip:3@1#12664657943226143077,encoder-offset:22@9#12360203548088738391", FINDINGS[0]),
    ] {
        assert_eq!(known_finding(&parse_schedule(schedule).unwrap()), Some(finding));
        let out = sim(&["campaign", "--replay-campaign", episode, "--fault-schedule", schedule]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(1), "{finding} fixed? {episode} {schedule}:\n{stdout}");
        assert!(stdout.contains("verdict: FAIL") && stdout.contains(schedule), "{stdout}");
        let clean = sim(&["campaign", "--replay-campaign", episode, "--fault-schedule", ""]);
        assert_eq!(clean.status.code(), Some(0), "{}", String::from_utf8_lossy(&clean.stdout));
    }
}

/// The minimal schedules of the fixed findings (F1 to F6) replay with 0 hard violations, and `known_finding` no longer
/// names them: should one fail again, CI reports it as new.
#[test]
fn the_fixed_findings_stay_fixed() {
    for (episode, schedule, fixed) in [
        // F1: a fix 500 m off, accepted once the gate had widened, is disputed: the UAV hovers.
        ("1:3", "telemetry-jump:7@2#8029792362400000817", FIXED_FINDINGS[0]),
        ("24:77", "telemetry-jump:7@25#17244907631969105422", FIXED_FINDINGS[0]),
        // F2: an encoder 0.1 rad off from slot 0 is hedged against the rest pose.
        ("24:29", "encoder-offset:1@0#11310900014328384084", FIXED_FINDINGS[1]),
        ("1:76", "encoder-offset:1@0#12349520131947244166", FIXED_FINDINGS[1]),
        // F3: an offset with a stuck or slipping positioner; two offsets that cancel or add.
        ("24:158", "encoder-offset:2@9#775315968843296299,pose-slip:1@1#4657315922216254358", FIXED_FINDINGS[2]),
        ("1:623", "encoder-offset:1@30#7448875095954849916,pose-stuck:1@11#7478481510325450404", FIXED_FINDINGS[2]),
        ("24:591", "encoder-offset:13@28#3062340773651846727,pose-stuck:2@11#2283869940091864771", FIXED_FINDINGS[2]),
        ("24:7583", "encoder-offset:10@31#743545826134391624,pose-stuck:1@1#8566760614729916057", FIXED_FINDINGS[2]),
        (
            "24:11380",
            "pose-slip:2@1#10147501030481390818,telemetry-stale:7@42#9275326489165118543,encoder-offset:2@49#226535250341887448",
            FIXED_FINDINGS[2],
        ),
        ("24:24076", "pose-stuck:1@1#9479741227264393091,encoder-offset:1@11#2234652971523384301", FIXED_FINDINGS[2]),
        ("24:25473", "encoder-offset:19@32#8403706643050456579,encoder-offset:15@36#16486770734866447210", FIXED_FINDINGS[2]),
        (
            "24:70983",
            "encoder-offset:20@2#5625069650419105288,encoder-offset:9@12#3373512278678985430,pose-stuck:1@1#13935529002369828041",
            FIXED_FINDINGS[2],
        ),
        (
            "2026:61210",
            "pose-stuck:2@1#10300584271664165510,encoder-offset:1@31#13607402019774692993,encoder-offset:15@6#3086911148469058703",
            FIXED_FINDINGS[2],
        ),
        ("777:1579", "pose-stuck:1@1#6715699036149135840,encoder-offset:10@27#8594775643654278749", FIXED_FINDINGS[2]),
        // F4: a slip stops half-way; that pose is checked before the move.
        ("24:11531", "pose-slip:1@1#4577027238369757951", FIXED_FINDINGS[3]),
        // F5: three slips in a row; each reading is the half-way pose, trusted.
        ("24:17446", "pose-slip:3@11#11120027569881908672", FIXED_FINDINGS[4]),
        // F6: two opposite jumps of one UAV in one slot; the fix is displaced once.
        ("24:15181", "telemetry-jump:1@8#16173952484215354292,telemetry-jump:1@8#7375017738304027796", FIXED_FINDINGS[5]),
    ] {
        assert_eq!(known_finding(&parse_schedule(schedule).unwrap()), None, "{fixed}");
        let trace = std::env::temp_dir().join(format!("firmware-sim-fixed-{}-{}.trace", std::process::id(), episode.replace(':', "_")));
        let out = sim(&["campaign", "--replay-campaign", episode, "--fault-schedule", schedule, "--trace", trace.to_str().unwrap()]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(0), "{episode} {schedule}:\n{stdout}");
        assert!(stdout.contains("hard violations total: 0 (plant's own count: 0)") && stdout.contains("verdict: PASS"), "{stdout}");
        // Each minimal schedule has a golden trace: the fix replays bit for bit.
        let golden = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("golden/campaign/{}.trace", episode.replace(':', "_")));
        let actual = std::fs::read_to_string(&trace).unwrap();
        if std::env::var_os("SIXDMA_BLESS").is_some() {
            std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
            std::fs::write(&golden, &actual).unwrap();
        }
        let expected = std::fs::read_to_string(&golden).unwrap_or_else(|e| panic!("{}: {e} (SIXDMA_BLESS=1 cargo test)", golden.display()));
        assert!(
            expected == actual,
            "{}: the replay differs (if intended: SIXDMA_BLESS=1 cargo test -p sixdma-firmware-sim --test campaign)",
            golden.display()
        );
    }
}

/// The short campaign CI runs (`cargo test --workspace`, in `cargo xtask ci`): no panic, no
/// early stop, every sampled replay identical, and every hard violation shrinks to one of the
/// open findings (a new one fails here, with its replay command).
#[test]
fn a_short_campaign_finds_nothing_new() {
    let mut c = Campaign::new(1000, 2024);
    c.jobs = 2;
    c.replay_every = 25;
    let started = std::time::Instant::now();
    let report = campaign::run(&c);
    eprintln!("{}\n{}in {:.1} s", report.summary_line(), report.details(), started.elapsed().as_secs_f64());
    assert_eq!(report.episodes, 1000);
    assert_eq!((report.panics, report.errors, report.replay_mismatches), (0, 0, 0), "{}", report.summary_line());
    assert_eq!(report.replays, 40);
    assert!(report.episodes_by_kind.iter().all(|&n| n >= 100), "{:?}", report.episodes_by_kind);
    with_loaded(&c, |loaded| {
        // The worst slot the report names per numeric mode is that episode's own worst slot.
        for mode in 0..2 {
            let worst = Episode::draw(c.seed, report.insn_max_episode[mode], false, &c.scenario);
            let out = campaign::run_episode(loaded, &worst, &worst.schedule);
            assert_eq!((worst.mode == sixdma_core::controller::InferenceMode::Fixed) as usize, mode);
            assert!(
                report.insn_max[mode] > 0 && out.insn_max == report.insn_max[mode],
                "{} against {}",
                out.insn_max,
                report.insn_max[mode]
            );
        }
        for (index, why) in &report.failures {
            let ep = Episode::draw(c.seed, *index, false, &c.scenario);
            let small = campaign::shrink(loaded, &ep);
            assert!(
                known_finding(&small).is_some(),
                "a new finding ({why}): cargo xtask sim {}",
                campaign::replay_args(c.seed, *index, &small)
            );
        }
    });
}

/// Issue 23 as a campaign dimension: episodes whose UAVs join, leave or never come, with the
/// faults on top; every drawn scenario is valid, the draws vary, and the campaign passes.
#[test]
fn presence_campaigns_draw_valid_windows_and_pass() {
    let mut c = Campaign::new(400, 9);
    c.presence = true;
    let mut partial = 0;
    for index in 0..400 {
        let ep = c.episode(index);
        let s = ep.scenario(&c.scenario);
        s.validate().unwrap();
        if ep.windows != c.scenario.uav_window_slots {
            partial += 1;
        }
        // The instance and the schedule are those of the episode without presence.
        let plain = Episode::draw(c.seed, index, false, &c.scenario);
        assert_eq!((plain.plant_seed, plain.schedule.clone()), (ep.plant_seed, ep.schedule.clone()));
    }
    assert!((120..=280).contains(&partial), "{partial} of 400 episodes with partial windows");
    let out = sim(&["campaign", "--campaign", "400", "--campaign-seed", "9", "--presence"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("PASS"), "{stdout}");
}

/// UAVs released on arrival as a campaign dimension (`--release-on-arrival`, with
/// `--presence`): the episodes that draw windows (about half) draw the flags too, from their
/// own stream, so the windows, the instance and the schedule stay those of the presence
/// campaign.
#[test]
fn release_campaigns_flag_only_presence_episodes_and_pass() {
    let mut presence = Campaign::new(400, 9);
    presence.presence = true;
    let mut release = presence.clone();
    release.release_on_arrival = true;
    let mut flagged = 0;
    for index in 0..400 {
        let (a, b) = (presence.episode(index), release.episode(index));
        assert_eq!((a.windows, a.plant_seed, a.schedule.clone(), a.released), (b.windows, b.plant_seed, b.schedule.clone(), 0));
        if b.released != 0 {
            flagged += 1;
            assert!(b.describe().contains("released on arrival: UAV"), "{}", b.describe());
            b.scenario(&release.scenario).validate().unwrap();
        }
    }
    assert!((100..=280).contains(&flagged), "{flagged} of 400 episodes with flags");
    let out = sim(&["campaign", "--campaign", "400", "--campaign-seed", "9", "--presence", "--release-on-arrival"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("PASS"), "{stdout}");
    // UAVs did leave before their windows' ends (the plant's release is exercised).
    let line =
        stdout.lines().find(|l| l.starts_with("released on arrival before their leave slot: ")).unwrap_or_else(|| panic!("{stdout}"));
    let slots: u64 = line.split(' ').nth(7).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{line}"));
    assert!(slots > 0, "{line}");
    let out = sim(&["campaign", "--campaign", "10", "--release-on-arrival"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs --presence"));
}

/// F8 and F9 (issue 23), each a minimal schedule of a presence campaign that failed before its
/// fix; each replays clean, bit for bit against its golden trace.
/// - F8: a jump at the slot a UAV joins was its first fix, trusted alone; the UAV flew out of
///   the flight area. Fixed: the joiner's first fix is gated against its nominal start.
/// - F9: an encoder offset while a UAV that never comes is parked behind the surface: its
///   parked fix ruled out the true pose hypothesis, and a present UAV crossed the plane.
///   Fixed: an absent UAV stands at its join or leave point for the controller.
#[test]
fn the_presence_findings_stay_fixed() {
    for (episode, schedule, needle) in [
        ("9:13", "telemetry-jump:10@0#16026260741928686792", "windows [10, 46)"),
        ("23:9690", "encoder-offset:1@18#7802676847607344477", "windows [3, 39) [0, 0)"),
    ] {
        let trace = std::env::temp_dir().join(format!("firmware-sim-presence-{}-{}.trace", std::process::id(), episode.replace(':', "_")));
        let out = sim(&[
            "campaign",
            "--replay-campaign",
            episode,
            "--fault-schedule",
            schedule,
            "--presence",
            "--trace",
            trace.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(0), "{stdout}");
        assert!(stdout.contains(needle) && stdout.contains("hard violations total: 0"), "{stdout}");
        let golden =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("golden/campaign/{}_presence.trace", episode.replace(':', "_")));
        let actual = std::fs::read_to_string(&trace).unwrap();
        if std::env::var_os("SIXDMA_BLESS").is_some() {
            std::fs::write(&golden, &actual).unwrap();
        }
        let expected = std::fs::read_to_string(&golden).unwrap_or_else(|e| panic!("{}: {e} (SIXDMA_BLESS=1 cargo test)", golden.display()));
        assert!(expected == actual, "{}: the replay differs", golden.display());
        if episode == "9:13" {
            // The refusal is in the trace: UAV 0's fix at its join (slot 10) is rejected.
            let slot10 = actual.lines().find(|l| l.starts_with("k=10 ")).unwrap();
            assert!(slot10.contains(" in=x"), "{slot10}");
        }
    }
}

/// Link faults as a campaign dimension (`--link`): every episode crosses the wire, about half
/// draw faults on it from their own stream (the instance, windows and schedule stay those of
/// the campaign without it), and the campaign passes, its replays identical.
#[test]
fn link_campaigns_keep_the_instance_and_pass() {
    let mut c = Campaign::new(300, 12);
    c.presence = true;
    c.link = true;
    let mut faulty = 0;
    for index in 0..300 {
        let ep = c.episode(index);
        let mut plain = c.clone();
        plain.link = false;
        let p = plain.episode(index);
        assert_eq!((p.plant_seed, &p.schedule, p.windows), (ep.plant_seed, &ep.schedule, ep.windows));
        assert!(ep.over_the_wire && ep.link_faults.len() <= 4);
        faulty += !ep.link_faults.is_empty() as u32;
    }
    assert!((90..=210).contains(&faulty), "{faulty} of 300 episodes with link faults");
    let out = sim(&["campaign", "--campaign", "300", "--campaign-seed", "12", "--presence", "--link", "--replay-every", "10"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("PASS"), "{stdout}");
}
