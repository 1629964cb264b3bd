//! The board image in QEMU, processor-in-the-loop, against the host CLI: one AP trial of the
//! paper's experiment gives the in-process simulator's Table 1 row, and a host killed
//! mid-stream leaves the board holding within its motion watchdog.
//!
//! Needs `qemu-system-arm` and the Cortex-M4F image built with its `measure` feature (which
//! prints the board's state changes over semihosting), named by `ZEROSLACK_BOARD_IMAGE`;
//! `scripts/test-all.sh` builds it with `scripts/board-qemu.sh` and runs this test. Without
//! them the test says it skipped. The killed host is the `zeroslack` binary of this build
//! (`cargo build -p host-cli --bin zeroslack`).
//!
//! The plant behind the image is `firmware-sim`'s PIL server, in this process; the plant of
//! both runs has its random draws (tracker and force-sensor noise, friction and stiffness
//! drift) at zero. Those draws are functions of the board tick since boot, and over a link
//! the ticks from boot to a trial depend on wall time (the board boots before the host
//! connects, each handshake takes a round trip): with the default plant the two rows differ
//! by the noise's realisation (measured 0.041 deg of angle MAE, about the tracker's
//! 0.3 deg / sqrt(160 samples)), which says nothing of the loop on the chip.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::{BufRead, BufReader};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use firmware_sim::pil::PilServer;
use firmware_sim::plant::PlantConfig;
use firmware_sim::tracker_server::TrackerPort;

mod common;

/// The image to run, named by this variable.
const IMAGE_VAR: &str = "ZEROSLACK_BOARD_IMAGE";
/// The link settings of a 921,600-baud UART: telemetry every 10 ticks with the angles only, a
/// trajectory point every 20 ticks, 1.5 s of lead.
const LINK: [&str; 8] = [
    "--telemetry-every",
    "10",
    "--telemetry-fields",
    "angles",
    "--point-every",
    "20",
    "--lead-ticks",
    "1500",
];
/// How far the rows may differ (deg of angle, mm of position): the board ticks between the
/// host's commands differ (the plant settles a little longer after pretensioning over a
/// link), so the tracker's 40 Hz samples fall at other instants of the plant's motion.
const ROW_TOLERANCE: f64 = 0.01;

/// The test's temporary directory; the test removes it when it passes.
fn tmp_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("zeroslack-qemu-pil-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default plant without its random draws (see the module docs).
fn quiet_plant() -> PlantConfig {
    let mut p = PlantConfig::default();
    p.motors.force_noise_n = 0.0;
    p.drift.friction_rms = 0.0;
    p.drift.stiffness_rms = 0.0;
    p.drift.friction_wear_per_m = 0.0;
    p.tracker.position_rms_mm = 0.0;
    p.tracker.orientation_rms_deg = 0.0;
    p
}

/// A free TCP port on loopback (for QEMU's UART0 server).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The `zeroslack` binary beside this test's (`target/<profile>/zeroslack`).
fn zeroslack_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join("zeroslack");
    assert!(
        bin.exists(),
        "{} is missing: cargo build -p host-cli --bin zeroslack",
        bin.display()
    );
    bin
}

/// The short experiment's arguments with the link settings and `extra`.
fn experiment_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut argv = common::short_experiment_args(out, extra);
    argv.extend(LINK.iter().map(|s| (*s).to_owned()));
    argv
}

/// One line of the image's state log: `state NAME at_tick T watchdog_ms W`.
#[derive(Debug, Clone, PartialEq)]
struct StateLine {
    state: String,
    tick: u32,
    watchdog_ms: u16,
}

fn parse_state_line(line: &str) -> Option<StateLine> {
    let w: Vec<&str> = line.split_whitespace().collect();
    match w.as_slice() {
        ["state", name, "at_tick", t, "watchdog_ms", ms] => Some(StateLine {
            state: (*name).to_owned(),
            tick: t.parse().ok()?,
            watchdog_ms: ms.parse().ok()?,
        }),
        _ => None,
    }
}

/// The Cortex-M4F image running in QEMU with the plant stepped in lockstep in this process.
struct QemuBoard {
    qemu: Child,
    log: PathBuf,
    addr: String,
    tracker: String,
    tick: Arc<AtomicU32>,
    plant: Option<JoinHandle<()>>,
}

impl QemuBoard {
    /// Starts the plant server in `dir` (its motor port's files) and QEMU there, and waits
    /// for UART0's port.
    fn start(image: &Path, dir: &Path, plant: PlantConfig) -> Self {
        let tracker = TrackerPort::bind("127.0.0.1:0").unwrap();
        let tracker_addr = tracker.local_addr().unwrap().to_string();
        let server = PilServer::open(dir, plant, tracker, 1000, Duration::from_secs(5)).unwrap();
        let tick = server.shared_tick();
        let port = free_port();
        let log = dir.join("qemu.log");
        let out = std::fs::File::create(&log).unwrap();
        let qemu = Command::new("qemu-system-arm")
            .current_dir(dir)
            .args(["-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic"])
            .args(["-monitor", "none", "-icount", "shift=0,sleep=off"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .arg("-serial")
            .arg(format!("tcp:127.0.0.1:{port},server=on,wait=off"))
            .arg("-kernel")
            .arg(image)
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .expect("cannot start qemu-system-arm");
        // Until the board stops answering (QEMU killed at the end): real time at most.
        let plant = std::thread::spawn(move || {
            let _ = server.run(None, 1.0);
        });
        let addr = format!("127.0.0.1:{port}");
        let t0 = Instant::now();
        while TcpStream::connect(&addr).is_err() {
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "QEMU never listened on {addr}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        Self {
            qemu,
            log,
            addr,
            tracker: tracker_addr,
            tick,
            plant: Some(plant),
        }
    }

    /// The state lines the image has printed so far.
    fn states(&self) -> Vec<StateLine> {
        let f = std::fs::File::open(&self.log).unwrap();
        BufReader::new(f)
            .lines()
            .map_while(Result::ok)
            .filter_map(|l| parse_state_line(&l))
            .collect()
    }

    /// Waits (up to `within` of wall time) for a state line after the first `skip` that
    /// satisfies `want`.
    fn wait_state(
        &self,
        skip: usize,
        within: Duration,
        want: impl Fn(&StateLine) -> bool,
    ) -> StateLine {
        let t0 = Instant::now();
        loop {
            if let Some(l) = self.states().into_iter().skip(skip).find(&want) {
                return l;
            }
            assert!(
                t0.elapsed() < within,
                "no such state line within {within:?}: {:?}",
                self.states()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn status(&self) -> serde_json::Value {
        let out = Command::new(zeroslack_bin())
            .args(["status", "--connect", &self.addr, "--json", "-"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "status: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    }
}

impl Drop for QemuBoard {
    fn drop(&mut self) {
        let _ = self.qemu.kill();
        let _ = self.qemu.wait();
        // The plant's server stops at its timeout once the board is gone.
        if let Some(p) = self.plant.take() {
            let _ = p.join();
        }
    }
}

/// The rows' figures: MAE and standard deviation of the position (mm) and angle (deg) errors.
const KEYS: [&str; 4] = [
    "position_mae_mm",
    "position_std_mm",
    "angle_mae_deg",
    "angle_std_deg",
];

#[test]
fn the_qemu_board_gives_the_in_process_row_and_holds_when_its_host_is_killed() {
    let Some(image) = std::env::var_os(IMAGE_VAR).map(PathBuf::from) else {
        println!(
            "skipped: set {IMAGE_VAR} to the M4F board image (scripts/board-qemu.sh builds it)"
        );
        return;
    };
    if Command::new("qemu-system-arm")
        .arg("--version")
        .output()
        .is_err()
    {
        println!("skipped: qemu-system-arm is not installed");
        return;
    }
    assert!(
        image.exists(),
        "{IMAGE_VAR}={}: no such file",
        image.display()
    );
    let dir = tmp_dir();
    let plant_file = dir.join("plant.toml");
    std::fs::write(&plant_file, quiet_plant().to_toml().unwrap()).unwrap();
    let plant_arg = plant_file.to_str().unwrap();

    let in_process = common::run_experiment(&experiment_args(
        &dir.join("in-process.mcap"),
        &["--plant", plant_arg],
    ));

    let pil_dir = dir.join("board");
    std::fs::create_dir_all(&pil_dir).unwrap();
    let board = QemuBoard::start(&image, &pil_dir, quiet_plant());
    let wall = Instant::now();
    let qemu = common::run_experiment(&experiment_args(
        &dir.join("qemu.mcap"),
        &["--connect", &board.addr, "--tracker", &board.tracker],
    ));
    println!(
        "QEMU run: {:.1} s of wall time, {} board ticks",
        wall.elapsed().as_secs_f64(),
        board.tick.load(Ordering::Relaxed)
    );
    for row in ["no_comp", "comp"] {
        for key in KEYS {
            let (a, b) = (
                in_process[row][key].as_f64().unwrap(),
                qemu[row][key].as_f64().unwrap(),
            );
            println!(
                "{row}.{key}: in process {a:.6}, QEMU board {b:.6}, difference {:.2e}",
                (a - b).abs()
            );
            assert!(
                (a - b).abs() <= ROW_TOLERANCE,
                "{row}.{key}: in process {a} vs QEMU {b}"
            );
        }
    }
    for (run_a, run_b) in in_process["runs"]
        .as_array()
        .unwrap()
        .iter()
        .zip(qemu["runs"].as_array().unwrap())
    {
        assert_eq!(
            run_a["samples"], run_b["samples"],
            "tracker samples per run"
        );
    }
    let after = board.status();
    assert!(
        matches!(after["state"].as_str(), Some("holding" | "ready")) && after["fault"].is_null(),
        "the board after the experiment: {after}"
    );
    common::python_check(&[&dir.join("qemu.mcap")]);

    // A host killed mid-stream: the board holds within its watchdog of the last frame.
    let seen = board.states().len();
    let mut host = Command::new(zeroslack_bin())
        .args(experiment_args(
            &dir.join("killed.mcap"),
            &["--connect", &board.addr, "--tracker", &board.tracker],
        ))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let tracking = board.wait_state(seen, Duration::from_secs(60), |l| l.state == "tracking");
    // Two seconds into the trial's six of motion.
    let t0 = Instant::now();
    while board.tick.load(Ordering::Relaxed) < tracking.tick + 2000 {
        assert!(t0.elapsed() < Duration::from_secs(30), "the board stalled");
        std::thread::sleep(Duration::from_millis(5));
    }
    let before_kill = board.states().len();
    host.kill().unwrap();
    let killed_at = board.tick.load(Ordering::Relaxed);
    let _ = host.wait();
    let states = board.states();
    assert_eq!(
        states.get(before_kill - 1).map(|l| l.state.as_str()),
        Some("tracking"),
        "the board was not tracking when its host was killed: {states:?}"
    );
    let watchdog_ms = tracking.watchdog_ms;
    let next = board.wait_state(before_kill, Duration::from_secs(10), |_| true);
    let held_after = i64::from(next.tick) - i64::from(killed_at);
    println!(
        "host killed at board tick {killed_at}; the board went {} at tick {} ({held_after} ticks later; watchdog {watchdog_ms} ms)",
        next.state, next.tick
    );
    assert_eq!(next.state, "holding", "{next:?}");
    assert!(
        (0..=i64::from(watchdog_ms) + 1).contains(&held_after),
        "held {held_after} ticks after the kill, watchdog {watchdog_ms} ms"
    );
    let after = board.status();
    assert!(
        after["state"] == "holding" && after["fault"].is_null(),
        "the board after its host was killed: {after}"
    );
    drop(board);
    let _ = std::fs::remove_dir_all(&dir);
}
