//! Killing the launcher itself with SIGKILL leaves no node behind: every
//! child sees its standard input close, stops its robot and exits.

use std::time::{Duration, Instant};

use nix::sys::signal::Signal;
use tests::{scenario_path, temp_dir, Guard};

/// Children of `parent` from /proc (pid, state).
fn children(parent: i32) -> Vec<(i32, char)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: comm may hold spaces, so split after ')'.
        let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r.trim().to_string()) else {
            continue;
        };
        let mut fields = rest.split_whitespace();
        let state = fields.next().and_then(|s| s.chars().next()).unwrap_or('?');
        let ppid: i32 = fields.next().and_then(|p| p.parse().ok()).unwrap_or(-1);
        if ppid == parent {
            out.push((pid, state));
        }
    }
    out
}

fn alive(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !matches!(
            stat.rsplit_once(')')
                .and_then(|(_, r)| r.trim().chars().next()),
            Some('Z') | Some('X')
        ),
        Err(_) => false,
    }
}

#[test]
fn sigkill_of_rendezvous_leaves_no_orphan() {
    // A whole system, started and killed: it runs alone.
    let _serial = tests::one_system_at_a_time();
    let runs = temp_dir("runs");
    let args = [
        "up".into(),
        scenario_path("fig5").display().to_string(),
        "--clock".into(),
        "realtime".into(),
        "--runs-dir".into(),
        runs.display().to_string(),
    ];
    let up = Guard::spawn("rendezvous", "rendezvous", &args, &runs.join("up.log")).expect("starts");
    // Wait for the world, camera, controller and four agents (the
    // recorder is a thread of the launcher's own router).
    let until = Instant::now() + Duration::from_secs(30);
    let kids = loop {
        let k = children(up.pid());
        if k.len() == 7 {
            break k;
        }
        assert!(
            Instant::now() < until,
            "only {} children after 30 s",
            k.len()
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_secs(2));
    up.signal(Signal::SIGKILL);
    let until = Instant::now() + Duration::from_secs(15);
    loop {
        let left: Vec<i32> = kids.iter().map(|k| k.0).filter(|&p| alive(p)).collect();
        if left.is_empty() {
            break;
        }
        assert!(
            Instant::now() < until,
            "nodes still running 15 s after the launcher died: {left:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(up);
}
