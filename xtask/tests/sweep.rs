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

/// Every file under `root` (relative path -> bytes), timing.json aside.
fn tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, into: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, into);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().to_string();
                if rel != "timing.json" {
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

fn cells(out: &Path) -> usize {
    std::fs::read_dir(out.join(NAME).join("cells"))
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
    let work = std::fs::read_dir(out.join(NAME).join("work")).ok()?;
    work.filter_map(|e| {
        let text = std::fs::read_to_string(e.ok()?.path().join("checkpoint.json")).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).ok()?;
        v["step"].as_u64().map(|s| s as usize)
    })
    .min()
}

#[test]
fn killed_and_resumed_sweep_writes_the_uninterrupted_report() {
    let root = scratch("resume");
    let (whole, killed) = (root.join("whole"), root.join("killed"));
    ok(&reproduce(20, &whole, &[]));
    assert_eq!(cells(&whole), 6);
    assert!(!whole.join(NAME).join("work").exists());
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
    let _ = std::fs::remove_dir_all(&root);
}
