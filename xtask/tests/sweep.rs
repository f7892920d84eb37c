//! The sweep machinery end to end, through the built `xtask` binary and the
//! test-only `selftest-sweep` experiment (2 configs x 3 seeds, each cell a
//! 10-step chain that checkpoints every step): a run killed with SIGKILL and
//! resumed, and a run split into two shards and merged, write the same output
//! tree, byte for byte, as an uninterrupted run (timing.json aside), whatever
//! the thread count; bad input exits 2 and writes nothing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const NAME: &str = "selftest-sweep";

/// A fresh scratch folder for one test.
fn scratch(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xtask-sweep-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The xtask binary with the test-only experiment registered, `ms` milliseconds
/// per chain step, run from the package folder (so every run sees the same commit).
fn xtask(ms: u64) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_xtask"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("STEINRL_SELFTEST", "1")
        .env("STEINRL_SELFTEST_STEP_MS", ms.to_string())
        .env("STEINRL_THREADS", "2")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn run(mut c: Command) -> Output {
    c.output().unwrap()
}

fn reproduce(ms: u64, out: &Path, extra: &[&str]) -> Output {
    reproduce_on(2, ms, out, extra)
}

/// `reproduce` with `threads` threads in the pool.
fn reproduce_on(threads: usize, ms: u64, out: &Path, extra: &[&str]) -> Output {
    let mut c = xtask(ms);
    c.env("STEINRL_THREADS", threads.to_string())
        .args(["reproduce", NAME, "--seeds", "3", "--out"])
        .arg(out)
        .args(extra);
    run(c)
}

fn ok(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "xtask failed ({:?}):\n{err}", o.status);
    err
}

/// Every file under `root` (relative path -> bytes), the timings (timing.json
/// and each experiment's cell_seconds.json) aside.
fn tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, into: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, into);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().to_string();
                if rel != "timing.json" && !rel.ends_with("cell_seconds.json") {
                    into.insert(rel, std::fs::read(&p).unwrap());
                }
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(root, root, &mut m);
    m
}

fn assert_same_tree(a: &Path, b: &Path) {
    let (ta, tb) = (tree(a), tree(b));
    assert_eq!(
        ta.keys().collect::<Vec<_>>(),
        tb.keys().collect::<Vec<_>>(),
        "file lists differ"
    );
    for (k, v) in &ta {
        assert!(v == &tb[k], "{k} differs between {a:?} and {b:?}");
    }
    for f in ["report.md", "report.html", "sweep.json"] {
        assert!(ta.contains_key(f), "no {f}");
    }
    assert!(ta.contains_key(&format!("{NAME}/chains.png")));
}

/// `b` holds what `a` does, byte for byte, besides the files whose names
/// contain `aside` (cells moved aside).
fn assert_same_tree_but(a: &Path, b: &Path, aside: &str) {
    let mut tb = tree(b);
    tb.retain(|k, _| !k.contains(aside));
    let ta = tree(a);
    assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
    for (k, v) in &ta {
        assert!(tb[k] == *v, "{k} differs");
    }
}

/// The stored cells under `out` (every experiment's: the store is shared).
fn cells(out: &Path) -> usize {
    std::fs::read_dir(out.join("cells"))
        .map(|d| {
            d.filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".json"))
            })
            .count()
        })
        .unwrap_or(0)
}

/// The highest checkpointed step of a cell still in progress, if any.
fn checkpoint_step(out: &Path) -> Option<usize> {
    let work = std::fs::read_dir(out.join("work")).ok()?;
    work.filter_map(|e| {
        let text = std::fs::read_to_string(e.ok()?.path().join("checkpoint.json")).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).ok()?;
        v["step"].as_u64().map(|s| s as usize)
    })
    .min()
}

/// Experiment `name`'s index in `out`: `(label, seed, key)` in the order asked.
fn index(out: &Path, name: &str) -> Vec<(String, u64, String)> {
    let v = json(&out.join(name).join("cells.json"));
    v.as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let label = e["label"].as_str().unwrap().to_string();
            (
                label,
                e["seed"].as_u64().unwrap(),
                e["key"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// The key of cell (`label`, `seed`) of experiment `name` in `out`.
fn key_of(out: &Path, name: &str, label: &str, seed: u64) -> String {
    index(out, name)
        .into_iter()
        .find(|(l, s, _)| l == label && *s == seed)
        .map(|(_, _, k)| k)
        .unwrap_or_else(|| panic!("{name} has no cell {label}/{seed}"))
}

/// The stored file of cell (`label`, `seed`) of experiment `name` in `out`.
fn cell_file(out: &Path, name: &str, label: &str, seed: u64) -> PathBuf {
    let key = key_of(out, name, label, seed);
    std::fs::read_dir(out.join("cells"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with(&format!("{key}-")) && n.ends_with(".json")
        })
        .unwrap_or_else(|| panic!("no file of cell {key}"))
}

#[test]
fn killed_and_resumed_sweep_writes_the_uninterrupted_report() {
    let root = scratch("resume");
    let (whole, killed) = (root.join("whole"), root.join("killed"));
    ok(&reproduce(20, &whole, &[]));
    assert_eq!(cells(&whole), 6);
    assert!(!whole.join("work").exists());
    let html = std::fs::read_to_string(whole.join("report.html")).unwrap();
    assert!(html.contains("data:image/png;base64,"));
    let md = std::fs::read_to_string(whole.join("report.md")).unwrap();
    assert!(md.contains(
        "Command: `STEINRL_SELFTEST=1 cargo xtask reproduce selftest-sweep --profile quick --seeds 3`"
    ));

    let mut c = xtask(20);
    c.args(["reproduce", NAME, "--seeds", "3", "--out"])
        .arg(&killed);
    let mut child = c.spawn().unwrap();
    let start = Instant::now();
    // Kill once two cells are stored and another is part way (checkpointed, not
    // near its end).
    loop {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before it could be killed"
        );
        if cells(&killed) >= 2 && checkpoint_step(&killed).is_some_and(|s| s < 7) {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "no progress");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let stored = cells(&killed);
    assert!((2..6).contains(&stored), "{stored} cells");
    assert!(!killed.join("report.md").exists());

    // Without --resume an existing sweep is refused (exit 2) and left alone.
    let before = tree(&killed);
    let refused = reproduce(20, &killed, &[]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));
    assert!(tree(&killed) == before);

    let err = ok(&reproduce(20, &killed, &["--resume"]));
    assert!(err.contains("resumed from step"), "{err}");
    assert_same_tree(&whole, &killed);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn two_shards_merged_write_the_unsharded_report() {
    let root = scratch("shards");
    let (whole, s1, s2, merged) = (
        root.join("whole"),
        root.join("s1"),
        root.join("s2"),
        root.join("merged"),
    );
    ok(&reproduce(2, &whole, &[]));
    // The shards run on one thread, the whole sweep on two.
    ok(&reproduce_on(1, 2, &s1, &["--shard", "1/2"]));
    ok(&reproduce_on(1, 2, &s2, &["--shard", "2/2"]));
    assert_eq!(cells(&s1) + cells(&s2), 6);
    assert!(cells(&s1) > 0 && cells(&s2) > 0);
    for s in [&s1, &s2] {
        assert!(!s.join("report.md").exists());
        assert!(!s.join(NAME).join("summary.json").exists());
    }

    // One shard alone: every missing cell is named, no report.
    let mut c = xtask(2);
    c.args(["merge"]).arg(&s1).arg("--out").arg(&merged);
    let partial = run(c);
    assert_eq!(partial.status.code(), Some(1));
    let err = String::from_utf8_lossy(&partial.stderr);
    assert!(
        err.contains(&format!("{} cells are missing", cells(&s2))),
        "{err}"
    );
    assert!(!merged.join("report.md").exists());

    let mut c = xtask(2);
    c.args(["merge"])
        .arg(&s1)
        .arg(&s2)
        .arg("--out")
        .arg(&merged);
    ok(&run(c));
    assert_same_tree(&whole, &merged);
    // The shards' cell times come along: one entry per cell.
    let seconds: std::collections::BTreeMap<String, f64> =
        serde_json::from_slice(&std::fs::read(merged.join("cell_seconds.json")).unwrap()).unwrap();
    assert_eq!(seconds.len(), 6, "{seconds:?}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_input_exits_2_and_writes_nothing() {
    let root = scratch("bad");
    let malformed = root.join("malformed.json");
    std::fs::write(&malformed, "{\"seeds\": 3,").unwrap();
    let unknown_key = root.join("unknown.json");
    std::fs::write(&unknown_key, "{\"seedz\": 3}").unwrap();
    let zero = root.join("zero.json");
    std::fs::write(&zero, "{\"seeds\": 0}").unwrap();
    let bad_list = root.join("bad_list.json");
    std::fs::write(&bad_list, "{\"seeds\": [3, 3]}").unwrap();
    let out = root.join("out");
    let cases: Vec<Vec<String>> = vec![
        vec!["reproduce".into(), "no-such-experiment".into()],
        vec![
            "reproduce".into(),
            NAME.into(),
            "--seeds".into(),
            "0".into(),
        ],
        vec![
            "reproduce".into(),
            NAME.into(),
            "--seeds".into(),
            "-1".into(),
        ],
        vec![
            "reproduce".into(),
            NAME.into(),
            "--seeds".into(),
            "5..5".into(),
        ],
        vec![
            "reproduce".into(),
            NAME.into(),
            "--seeds".into(),
            "3,7,3".into(),
        ],
        vec![
            "reproduce".into(),
            NAME.into(),
            "--seeds".into(),
            "1,x".into(),
        ],
        vec![
            "reproduce".into(),
            NAME.into(),
            "--shard".into(),
            "3/2".into(),
        ],
        vec![
            "reproduce".into(),
            NAME.into(),
            "--shard".into(),
            "one".into(),
        ],
        vec!["reproduce".into(), "--resume".into(), "--fresh".into()],
        vec![
            "reproduce".into(),
            "--config".into(),
            malformed.display().to_string(),
        ],
        vec![
            "reproduce".into(),
            "--config".into(),
            unknown_key.display().to_string(),
        ],
        vec![
            "reproduce".into(),
            "--config".into(),
            zero.display().to_string(),
        ],
        vec![
            "reproduce".into(),
            "--config".into(),
            root.join("absent.json").display().to_string(),
        ],
        vec![
            "reproduce".into(),
            "--config".into(),
            bad_list.display().to_string(),
        ],
        vec!["merge".into(), root.join("absent").display().to_string()],
    ];
    for args in cases {
        let mut c = xtask(1);
        c.args(&args).arg("--out").arg(&out);
        let o = run(c);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.trim().is_empty(), "{args:?}: no message");
        assert!(!out.exists(), "{args:?} wrote {out:?}");
    }
    // Malformed thread counts: a clear line, exit 2, nothing written.
    for (var, value) in [
        ("STEINRL_THREADS", "two"),
        ("STEINRL_THREADS", "0"),
        ("STEINRL_CANDLE_THREADS", "-1"),
    ] {
        let mut c = xtask(1);
        c.env(var, value)
            .args(["reproduce", "selftest-sweep", "--seeds", "1", "--out"])
            .arg(&out);
        let o = run(c);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{var}={value}: {err}");
        assert!(
            err.contains(var) && err.contains(value),
            "{var}={value}: {err}"
        );
        assert!(!out.exists(), "{var}={value} wrote {out:?}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// `reproduce` of `names` with `--seeds SEEDS`.
fn reproduce_seeds(names: &[&str], seeds: &str, out: &Path, extra: &[&str]) -> Output {
    let mut c = xtask(1);
    c.arg("reproduce")
        .args(names)
        .args(["--seeds", seeds, "--out"])
        .arg(out)
        .args(extra);
    run(c)
}

/// The cells experiment `name` asked for, as `label-seed`, sorted.
fn cell_names(out: &Path, name: &str) -> Vec<String> {
    let mut v: Vec<String> = index(out, name)
        .into_iter()
        .map(|(l, s, _)| format!("{l}-{s}"))
        .collect();
    v.sort();
    v
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn seed_ranges_and_lists_run_those_seeds_and_are_recorded() {
    let root = scratch("seedsets");
    let list = root.join("list");
    let err = ok(&reproduce_seeds(&[NAME], "11,3,7", &list, &[]));
    assert!(err.contains("3 seeds (3, 7, 11)"), "{err}");
    assert_eq!(
        cell_names(&list, NAME),
        ["a-11", "a-3", "a-7", "b-11", "b-3", "b-7"]
    );
    assert_eq!(
        json(&list.join("sweep.json"))["seeds"],
        serde_json::json!([3, 7, 11])
    );
    let summary = json(&list.join(NAME).join("summary.json"));
    assert_eq!(summary["seeds"], serde_json::json!([3, 7, 11]));
    let md = std::fs::read_to_string(list.join("report.md")).unwrap();
    assert!(
        md.contains("cargo xtask reproduce selftest-sweep --profile quick --seeds 3,7,11`"),
        "{md}"
    );
    assert!(md.contains("3 seeds (3, 7, 11)"), "{md}");
    assert!(md.contains("| quick | 3,7,11 |"), "{md}");
    // metrics.csv names the seeds themselves.
    let csv = std::fs::read_to_string(list.join(NAME).join("metrics.csv")).unwrap();
    assert!(csv.lines().any(|l| l.starts_with("0,11,")), "{csv}");

    let range = root.join("range");
    ok(&reproduce_seeds(&[NAME], "10..12", &range, &[]));
    assert_eq!(cell_names(&range, NAME), ["a-10", "a-11", "b-10", "b-11"]);
    let md = std::fs::read_to_string(range.join("report.md")).unwrap();
    assert!(md.contains("--seeds 10..12`"), "{md}");
    assert!(md.contains("2 seeds (10, 11)"), "{md}");

    // A cell depends on its seed only: seed 11 of the list is seed 11 of the range.
    for c in ["a", "b"] {
        assert_eq!(
            std::fs::read(cell_file(&list, NAME, c, 11)).unwrap(),
            std::fs::read(cell_file(&range, NAME, c, 11)).unwrap()
        );
    }
    assert_eq!(cells(&list), 6);
    // A config file takes the same forms.
    let cfg = root.join("config.json");
    std::fs::write(&cfg, "{\"seeds\": \"10..12\"}").unwrap();
    let from_file = root.join("from_file");
    let mut c = xtask(1);
    c.args(["reproduce", NAME, "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&from_file);
    ok(&run(c));
    assert_same_tree(&range, &from_file);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn resume_with_more_seeds_runs_only_the_new_ones() {
    let root = scratch("moreseeds");
    let (grown, whole) = (root.join("grown"), root.join("whole"));
    let err = ok(&reproduce_seeds(&[NAME], "2", &grown, &[]));
    assert!(err.contains("cells: 4 run, 0 reused"), "{err}");
    let first: BTreeMap<String, Vec<u8>> = tree(&grown.join("cells"));
    let seconds_file = grown.join("cell_seconds.json");
    let first_seconds = json(&seconds_file);
    let err = ok(&reproduce_seeds(&[NAME], "0..4", &grown, &["--resume"]));
    assert!(err.contains("cells: 4 run, 4 reused"), "{err}");
    // Each computed cell's seconds are kept across runs (timing.json holds the
    // last run only): the first run's 4 entries, unchanged, and the 4 new ones.
    let seconds = json(&seconds_file);
    let seconds = seconds.as_object().unwrap();
    assert_eq!(seconds.len(), 8, "{seconds:?}");
    for (key, s) in first_seconds.as_object().unwrap() {
        assert_eq!(&seconds[key], s, "{key}");
    }
    for c in ["a", "b"] {
        let key = key_of(&grown, NAME, c, 3);
        assert!(seconds[&key].as_f64().is_some_and(|s| s > 0.0), "{c}");
    }
    // The first run's cells are untouched.
    let after = tree(&grown.join("cells"));
    for (k, v) in &first {
        assert!(after[k] == *v, "{k} changed");
    }
    // A list that adds seed 7 to 0..4 runs its 2 cells only.
    ok(&reproduce_seeds(&[NAME], "4", &whole, &[]));
    assert_same_tree(&whole, &grown);
    let err = ok(&reproduce_seeds(&[NAME], "0..4,7", &grown, &["--resume"]));
    assert!(err.contains("cells: 2 run, 8 reused"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn unreadable_cells_are_moved_aside_and_recomputed() {
    let root = scratch("corrupt");
    let (whole, damaged) = (root.join("whole"), root.join("damaged"));
    ok(&reproduce(1, &whole, &[]));
    ok(&reproduce(1, &damaged, &[]));
    // Truncated (a disk-full write), garbled (a hand edit), and well-formed JSON
    // whose value is not what the experiment stores.
    let truncated = cell_file(&damaged, NAME, "a", 0);
    let bytes = std::fs::read(&truncated).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let garbled = cell_file(&damaged, NAME, "b", 1);
    std::fs::write(&garbled, "not a cell\n").unwrap();
    let wrong = cell_file(&damaged, NAME, "b", 2);
    let key = key_of(&damaged, NAME, "b", 2);
    let wrong_cell = format!(
        "{{\"key\": \"{key}\", \"config\": {{}}, \"seed\": 2, \"value\": {{\"oops\": 1}}}}"
    );
    std::fs::write(&wrong, wrong_cell).unwrap();
    let originals: Vec<(PathBuf, Vec<u8>)> = [&truncated, &garbled, &wrong]
        .iter()
        .map(|p| (p.to_path_buf(), std::fs::read(p).unwrap()))
        .collect();
    std::fs::remove_file(damaged.join("report.md")).unwrap();

    let err = ok(&reproduce(1, &damaged, &["--resume"]));
    for (p, old) in &originals {
        let aside = p.with_file_name(format!(
            "{}.corrupt",
            p.file_name().unwrap().to_string_lossy()
        ));
        assert!(
            err.contains(&format!("warning: {}", p.display())),
            "no warning naming {p:?}:\n{err}"
        );
        assert!(err.contains(&aside.display().to_string()), "{err}");
        assert_eq!(
            &std::fs::read(&aside).unwrap(),
            old,
            "{aside:?} is not the original"
        );
    }
    assert!(err.contains("cells: 3 run, 3 reused"), "{err}");
    // Apart from the files moved aside, the output is the uninterrupted one.
    assert_same_tree_but(&whole, &damaged, ".corrupt");

    // A second damage of the same cell keeps the first file aside too.
    std::fs::write(&garbled, "again\n").unwrap();
    let err = ok(&reproduce(1, &damaged, &["--resume"]));
    let second = format!("{}.corrupt-2", garbled.display());
    assert!(err.contains(&second), "{err}");
    assert_eq!(std::fs::read(&second).unwrap(), b"again\n");

    // merge leaves an unreadable shard cell out, says so, and reports it missing.
    let (s1, s2, merged) = (root.join("s1"), root.join("s2"), root.join("merged"));
    ok(&reproduce_on(1, 1, &s1, &["--shard", "1/2"]));
    ok(&reproduce_on(1, 1, &s2, &["--shard", "2/2"]));
    let bad = std::fs::read_dir(s2.join("cells"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .unwrap();
    std::fs::write(&bad, "{\"key\": ").unwrap();
    let mut c = xtask(1);
    c.args(["merge"])
        .arg(&s1)
        .arg(&s2)
        .arg("--out")
        .arg(&merged);
    let o = run(c);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("warning: {}", bad.display())),
        "{err}"
    );
    assert!(err.contains("1 cells are missing"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn shared_cells_are_computed_once_and_the_report_is_the_same() {
    const SHARE: &str = "selftest-share";
    let root = scratch("share");
    let (alone, both) = (root.join("alone"), root.join("both"));
    let err = ok(&reproduce_seeds(&[SHARE], "3", &alone, &[]));
    assert!(err.contains("cells: 6 run, 0 reused"), "{err}");
    let err = ok(&reproduce_seeds(&[NAME, SHARE], "3", &both, &[]));
    // Config a is computed once: by whichever experiment asks first, while the
    // other waits for it.
    assert!(err.contains("cells: 3 run, 0 reused, 3 shared"), "{err}");
    assert!(err.contains("cells: 6 run, 0 reused"), "{err}");
    let (a, b) = (tree(&alone.join(SHARE)), tree(&both.join(SHARE)));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, v) in &a {
        assert!(
            b[k] == *v,
            "{SHARE}/{k} differs between a run alone and a shared one"
        );
    }
    // The shared cell is one cell: the same key in both, one file.
    assert_eq!(key_of(&both, SHARE, "a", 1), key_of(&both, NAME, "a", 1));
    assert_eq!(cells(&both), 9);
    // A shard computes its share: the shared cells it owns are taken when
    // selftest-sweep's shard holds them, else computed.
    let (s1, s2, merged) = (root.join("s1"), root.join("s2"), root.join("merged"));
    for (k, s) in [("1/2", &s1), ("2/2", &s2)] {
        ok(&reproduce_seeds(&[NAME, SHARE], "3", s, &["--shard", k]));
    }
    let mut c = xtask(1);
    c.args(["merge"])
        .arg(&s1)
        .arg(&s2)
        .arg("--out")
        .arg(&merged);
    ok(&run(c));
    assert_same_tree(&both, &merged);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn changed_settings_are_other_cells() {
    let root = scratch("stale");
    let (whole, changed) = (root.join("whole"), root.join("changed"));
    ok(&reproduce(1, &whole, &[]));
    ok(&reproduce(1, &changed, &[]));
    let b0 = cell_file(&changed, NAME, "b", 0);
    assert_eq!(json(&b0)["config"]["rho"], 0.9);

    // Config b's rho changes: it is another config, hence three other cells,
    // computed; a's are reused, the old b cells are kept and said to be
    // asked for by no experiment now.
    let mut c = xtask(1);
    c.env("STEINRL_SELFTEST_RHO_B", "0.7")
        .args(["reproduce", NAME, "--seeds", "3", "--resume", "--out"])
        .arg(&changed);
    let err = ok(&run(c));
    assert!(err.contains("cells: 3 run, 3 reused"), "{err}");
    assert!(
        err.contains("3 stored cells are asked for by no experiment"),
        "{err}"
    );
    let new_b0 = cell_file(&changed, NAME, "b", 0);
    assert_ne!(new_b0, b0);
    assert_eq!(json(&new_b0)["config"]["rho"], 0.7);
    assert_ne!(json(&new_b0)["value"], json(&b0)["value"]);
    assert_eq!(cells(&changed), 9);

    // Back to the old rho: the old cells are found again, nothing is
    // computed, and the output is the uninterrupted run's plus the three
    // cells of rho 0.7.
    let err = ok(&reproduce(1, &changed, &["--resume"]));
    assert!(err.contains("cells: 0 run, 6 reused"), "{err}");
    let (tw, mut tc) = (tree(&whole), tree(&changed));
    tc.retain(|k, _| tw.contains_key(k));
    assert_eq!(tw, tc);
    let _ = std::fs::remove_dir_all(&root);
}
