//! Golden-trace replay (as RTIC's QEMU tests diff against expected output): the golden
//! configurations (plant seed 42, random weights seed 42) must reproduce the checked-in traces
//! byte for byte. Regenerate after an intended change with `cargo xtask sim --bless`.
use firmware_sim::scheduler::first_difference;
use firmware_sim::{golden_path, golden_trace, golden_traffic_path, golden_traffic_trace};
use sixdma_core::controller::InferenceMode;

type Run = fn(InferenceMode) -> Result<String, Box<dyn std::error::Error>>;

fn replay(mode: InferenceMode) {
    replay_of(mode, golden_path, golden_trace);
}

fn replay_of(mode: InferenceMode, path_of: fn(InferenceMode) -> std::path::PathBuf, run: Run) -> String {
    let path = path_of(mode);
    let expected = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e} (run `cargo xtask sim --bless`)", path.display()));
    let actual = run(mode).unwrap();
    if let Some(d) = first_difference(&expected, &actual) {
        panic!("{} differs from the replay: {d}\n(if the change is intended: cargo xtask sim --bless)", path.display());
    }
    // Header, 60 slots, end line.
    assert_eq!(actual.lines().count(), 62);
    assert!(actual.lines().next().unwrap().contains(&format!("numeric={}", mode.name())));
    actual
}

#[test]
fn golden_f32_trace_replays_bit_for_bit() {
    replay(InferenceMode::F32);
}

#[test]
fn golden_fixed_trace_replays_bit_for_bit() {
    replay(InferenceMode::Fixed);
}

/// UAVs that join and leave: the trace shows them absent (`a`) and zero-rated while they are
/// not in the system, with every constraint kept and every UAV home when it leaves.
#[test]
fn golden_traffic_traces_replay_bit_for_bit() {
    for mode in [InferenceMode::F32, InferenceMode::Fixed] {
        let trace = replay_of(mode, golden_traffic_path, golden_traffic_trace);
        let slot0 = trace.lines().nth(1).unwrap();
        // Slot 0 has a pose decision: UAV 0's agent ran (`.`) or did not fit the budget (`b`).
        assert!(slot0.contains(" iu=.aaa ") || slot0.contains(" iu=baaa "), "only UAV 0 is in the system at slot 0: {slot0}");
        assert!(trace.lines().nth(19).unwrap().contains(" iu=.... "), "all four at slot 18");
        let end = trace.lines().last().unwrap();
        assert!(end.contains(" hard=0 ") && end.contains(" miss=0 "), "{end}");
    }
}

/// The end line's hash is FNV-1a 64 of every byte before it, so a trace can be checked alone
/// (`sixdma_core::hash` is checked against the published FNV-1a vectors).
#[test]
fn end_line_hash_covers_the_trace_text() {
    let trace = golden_trace(InferenceMode::Fixed).unwrap();
    let end_at = trace.rfind("end ").unwrap();
    let h = sixdma_core::hash::fnv1a64(&trace.as_bytes()[..end_at]);
    assert!(trace.trim_end().ends_with(&format!("hash={h:016x}")), "{}", &trace[end_at..]);
}

#[test]
fn a_single_changed_bit_is_located() {
    let trace = golden_trace(InferenceMode::F32).unwrap();
    // Flip the last hex digit of the first slot's first observation word.
    let at = trace.find(" o6=").unwrap() + 4 + 7;
    let mut bytes = trace.clone().into_bytes();
    bytes[at] = if bytes[at] == b'0' { b'1' } else { b'0' };
    let changed = String::from_utf8(bytes).unwrap();
    let d = first_difference(&trace, &changed).expect("difference found");
    assert!(d.contains("line 2") && d.contains("field `o6`"), "{d}");
}
