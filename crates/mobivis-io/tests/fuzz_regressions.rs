//! Every input the fuzzers crashed on (`fuzz/regressions/TARGET/*`, saved
//! from `fuzz/artifacts/` once the reader was fixed) replayed through the
//! fuzz harness itself (`fuzz/src/lib.rs`, included here): with its
//! allocator, which aborts on an allocation past the cap, with its error
//! contract (bad input, one line), and with a panic hook that counts
//! panics even where a reader catches them (in a page, a panic aborts the
//! whole module, so caught is not good enough).
//!
//! One `#[test]` only: the harness's allocator and the panic hook are
//! global to this binary.

#![allow(unsafe_code)] // the harness's capped allocator

#[path = "../../../fuzz/src/lib.rs"]
#[allow(dead_code, unreachable_pub, missing_docs)]
mod harness;

use std::path::Path;
use std::sync::Mutex;

static PANICS: Mutex<Vec<String>> = Mutex::new(Vec::new());

#[test]
fn every_saved_crash_is_now_bad_input_within_the_cap() {
    std::panic::set_hook(Box::new(|info| {
        if let Ok(mut p) = PANICS.lock() {
            p.push(info.to_string());
        }
    }));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let targets = std::fs::read_to_string(root.join("targets.txt")).expect("fuzz/targets.txt");
    let mut replayed = 0;
    let mut failures = Vec::new();
    for target in targets.lines().map(str::trim).filter(|t| !t.is_empty()) {
        assert!(harness::run(target, b""), "fuzz/targets.txt names {target}, which the harness does not know");
        let Ok(dir) = std::fs::read_dir(root.join("regressions").join(target)) else { continue };
        let mut files: Vec<_> = dir.filter_map(|e| e.ok().map(|e| e.path())).collect();
        files.sort();
        for f in files {
            let bytes = std::fs::read(&f).unwrap();
            PANICS.lock().unwrap().clear();
            let escaped = std::panic::catch_unwind(|| harness::run(target, &bytes)).is_err();
            let panics = std::mem::take(&mut *PANICS.lock().unwrap());
            if escaped || !panics.is_empty() {
                failures.push(format!("{target}/{}: {}", f.file_name().unwrap().to_string_lossy(), panics.join(" | ")));
            }
            replayed += 1;
        }
    }
    let _ = std::panic::take_hook();
    println!("{replayed} saved crashes replayed");
    assert!(replayed >= 2, "fuzz/regressions/ holds the crashes found so far");
    assert!(failures.is_empty(), "crashes again:\n{}", failures.join("\n"));
}
