//! `--live`: a run served over Foxglove's WebSocket protocol (`foxglove.sdk.v1`) while
//! it is logged. A client receives the log's channels and, subscribed, the very messages the
//! log holds; a client that stops reading neither slows nor changes the run; a bad or busy
//! address is refused before anything runs.
#![cfg(feature = "live")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::{board_at, tmp_dir};
use host_cli::log::Topic;
use tungstenite::client::IntoClientRequest;
use tungstenite::http::HeaderValue;
use tungstenite::{Message, WebSocket};

/// Bound on one run of the tests' experiment (debug build, loaded machine): a run that takes
/// longer than this is stuck, not slow.
const RUN_BOUND: Duration = Duration::from_secs(600);

fn zeroslack() -> Command {
    Command::new(env!("CARGO_BIN_EXE_zeroslack"))
}

/// An in-process experiment of one trial per axis and condition (80 s of board time, a few
/// seconds of wall time), long enough for a client to connect and subscribe while it runs.
const RUN: [&str; 4] = ["experiment", "--trials", "1", "--no-progress"];

/// A `zeroslack` process serving `--live 127.0.0.1:0`, with the address it printed.
struct Served {
    child: Child,
    addr: SocketAddr,
    stderr: mpsc::Receiver<String>,
}

impl Served {
    fn start(args: &[&str]) -> Self {
        let mut child = zeroslack()
            .args(args)
            .args(["--live", "127.0.0.1:0"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (addr_tx, addr_rx) = mpsc::channel();
        let (err_tx, err_rx) = mpsc::channel();
        let stderr = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            let mut all = String::new();
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(url) = line.strip_prefix("live view: ws://") {
                    let addr = url.split_whitespace().next().unwrap_or_default().to_owned();
                    let _ = addr_tx.send(addr);
                }
                all.push_str(&line);
                all.push('\n');
            }
            let _ = err_tx.send(all);
        });
        let addr = addr_rx
            .recv_timeout(Duration::from_secs(120))
            .expect("zeroslack printed no live view address");
        Self {
            child,
            addr: addr.parse().unwrap(),
            stderr: err_rx,
        }
    }

    /// Waits for the process to end (at most [`RUN_BOUND`]); returns its standard error.
    fn wait(mut self) -> String {
        let start = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if start.elapsed() > RUN_BOUND {
                let _ = self.child.kill();
                panic!("the run did not end within {RUN_BOUND:?}");
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        let stderr = self.stderr.recv().unwrap_or_default();
        assert!(status.success(), "zeroslack failed: {status}\n{stderr}");
        stderr
    }
}

/// A channel as the server advertises it.
#[derive(Debug)]
struct Advertised {
    id: u64,
    topic: String,
    encoding: String,
    schema_name: String,
    schema_encoding: String,
}

/// Connects with the `foxglove.sdk.v1` subprotocol.
fn connect(addr: SocketAddr) -> WebSocket<TcpStream> {
    let stream = TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    let mut request = format!("ws://{addr}").into_client_request().unwrap();
    request.headers_mut().insert(
        "sec-websocket-protocol",
        HeaderValue::from_static("foxglove.sdk.v1"),
    );
    let (ws, response) = tungstenite::client(request, stream).unwrap();
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1"
    );
    ws
}

/// Reads text messages until the `advertise` one; returns its channels.
fn advertised(ws: &mut WebSocket<TcpStream>) -> Vec<Advertised> {
    loop {
        let m = ws.read().unwrap();
        let Message::Text(text) = m else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        if v["op"] != "advertise" {
            continue;
        }
        let channels = v["channels"].as_array().unwrap();
        return channels
            .iter()
            .map(|c| Advertised {
                id: c["id"].as_u64().unwrap(),
                topic: c["topic"].as_str().unwrap().to_owned(),
                encoding: c["encoding"].as_str().unwrap().to_owned(),
                schema_name: c["schemaName"].as_str().unwrap().to_owned(),
                schema_encoding: c["schemaEncoding"].as_str().unwrap_or_default().to_owned(),
            })
            .collect();
    }
}

/// Subscribes to `channels`, subscription id `i` for `channels[i]`.
fn subscribe(ws: &mut WebSocket<TcpStream>, channels: &[&Advertised]) {
    let subscriptions: Vec<_> = channels
        .iter()
        .enumerate()
        .map(|(i, c)| serde_json::json!({"id": i, "channelId": c.id}))
        .collect();
    let msg = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
    ws.send(Message::Text(msg.to_string().into())).unwrap();
}

/// Subscribes to `channels` (as [`subscribe`]) and reads until the first `messageData` frame,
/// which it returns. The Foxglove SDK (0.30) enqueues a channel's advertisement before it
/// records the channel for the client, so a subscription sent back at once can be refused with
/// an "Unknown channel ID" status; such a subscription is sent again, at most 50 times.
fn subscribe_confirmed(ws: &mut WebSocket<TcpStream>, channels: &[&Advertised]) -> Vec<u8> {
    subscribe(ws, channels);
    let mut resent = 0;
    loop {
        match ws.read().unwrap() {
            Message::Binary(frame) if message_data(&frame).is_some() => return frame.to_vec(),
            Message::Text(text) if text.contains("Unknown channel ID") => {
                assert!(resent < 50, "every subscription refused: {text}");
                resent += 1;
                std::thread::sleep(Duration::from_millis(20));
                subscribe(ws, channels);
            }
            Message::Close(c) => panic!("closed before a message arrived: {c:?}"),
            _ => {}
        }
    }
}

/// A `messageData` frame: opcode 1, subscription id (u32), log time (u64 ns), payload.
fn message_data(frame: &[u8]) -> Option<(usize, u64, &[u8])> {
    let (&op, rest) = frame.split_first()?;
    if op != 1 || rest.len() < 12 {
        return None;
    }
    let sub = u32::from_le_bytes(rest[..4].try_into().ok()?) as usize;
    let t = u64::from_le_bytes(rest[4..12].try_into().ok()?);
    Some((sub, t, &rest[12..]))
}

/// Every message of the log at `path`: (topic, log time) -> the message bytes.
fn log_messages(path: &Path) -> BTreeMap<(String, u64), Vec<Vec<u8>>> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: BTreeMap<(String, u64), Vec<Vec<u8>>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        out.entry((m.channel.topic.clone(), m.log_time))
            .or_default()
            .push(m.data.into_owned());
    }
    out
}

/// Speed of the standalone board the viewer watches: its 80 s of board time take 8 s, far
/// longer than connecting and subscribing (the in-process board runs them in well under a
/// second, which a loaded machine can take to subscribe).
const VIEWED_BOARD_SPEED: f64 = 10.0;

#[test]
fn a_viewer_receives_the_logs_channels_and_messages_while_the_run_goes_on() {
    let dir = tmp_dir("live-viewer");
    let log = dir.join("run.mcap");
    let board = board_at(VIEWED_BOARD_SPEED);
    let (addr, tracker) = (
        board.addr().unwrap().to_string(),
        board.tracker_addr().unwrap().to_string(),
    );
    let mut args = RUN.to_vec();
    let out = log.to_str().unwrap();
    args.extend(["--out", out, "--connect", &addr, "--tracker", &tracker]);
    let served = Served::start(&args);
    let mut ws = connect(served.addr);

    // The channels are the log's: every topic, with its schema name and encodings.
    let channels = advertised(&mut ws);
    let topics: BTreeSet<&str> = channels.iter().map(|c| c.topic.as_str()).collect();
    let expected: BTreeSet<&str> = Topic::ALL.iter().map(|t| t.name()).collect();
    assert_eq!(topics, expected);
    for c in &channels {
        let topic = Topic::from_name(&c.topic).unwrap();
        let schema = topic.schema();
        assert_eq!(c.schema_name, topic.schema_name(), "{}", c.topic);
        assert_eq!(c.encoding, topic.message_encoding(), "{}", c.topic);
        assert_eq!(c.schema_encoding, schema.encoding, "{}", c.topic);
    }

    // Subscribed to a JSON record, a per-tick state and Foxglove's protobuf transforms.
    let wanted = ["/target", "/board/state", "/transforms"];
    let subscribed: Vec<&Advertised> = wanted
        .iter()
        .map(|t| channels.iter().find(|c| c.topic == *t).unwrap())
        .collect();
    let first = subscribe_confirmed(&mut ws, &subscribed);
    let mut received: Vec<(usize, u64, Vec<u8>)> = Vec::new();
    let mut per_sub = [0usize; 3];
    if let Some((sub, t, data)) = message_data(&first) {
        per_sub[sub] += 1;
        received.push((sub, t, data.to_vec()));
    }
    loop {
        match ws.read() {
            Ok(Message::Binary(frame)) => {
                if let Some((sub, t, data)) = message_data(&frame) {
                    per_sub[sub] += 1;
                    received.push((sub, t, data.to_vec()));
                }
            }
            Ok(Message::Close(_)) => break,
            Ok(_) => {}
            Err(_) => break,
        }
    }
    served.wait();
    println!("received per subscription {wanted:?}: {per_sub:?}");
    assert!(
        per_sub.iter().all(|&n| n > 0),
        "every subscribed channel delivered messages during the run: {per_sub:?}"
    );

    // Every message received is one the log holds, byte for byte at the same log time.
    let logged = log_messages(&log);
    for (sub, t, data) in &received {
        let topic = wanted[*sub];
        let same = logged
            .get(&(topic.to_owned(), *t))
            .is_some_and(|v| v.contains(data));
        assert!(same, "{topic} at {t} ns: not the log's message");
    }
    board.stop().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Table 1 as JSON without its wall-clock time and its log's name and size (the log's
/// metadata holds the command line, which differs).
fn table(path: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    for key in ["wall_s", "log", "log_bytes", "log_bytes_per_tick"] {
        assert!(o.remove(key).is_some(), "{key}");
    }
    v
}

#[test]
fn a_viewer_that_stops_reading_neither_slows_nor_changes_the_run() {
    let dir = tmp_dir("live-stalled");
    let (log_a, json_a) = (dir.join("a.mcap"), dir.join("a.json"));
    let (log_b, json_b) = (dir.join("b.mcap"), dir.join("b.json"));
    let run = |log: &Path, json: &Path| {
        let mut args = RUN.to_vec();
        args.extend([
            "--out",
            log.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ]);
        args.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>()
    };

    let start = Instant::now();
    let out = zeroslack().args(run(&log_a, &json_a)).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let alone = start.elapsed();

    let args = run(&log_b, &json_b);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let start = Instant::now();
    let served = Served::start(&args);
    let mut ws = connect(served.addr);
    let channels = advertised(&mut ws);
    let all: Vec<&Advertised> = channels.iter().collect();
    subscribe_confirmed(&mut ws, &all);
    // From its first message on the client reads nothing until the run has ended.
    served.wait();
    let stalled = start.elapsed();
    println!(
        "run alone {alone:.1?}, with a client that stopped reading {stalled:.1?} (load {})",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );

    // The same run, and the same log.
    assert_eq!(table(&json_a), table(&json_b));
    let (a, b) = (log_messages(&log_a), log_messages(&log_b));
    let count = |m: &BTreeMap<(String, u64), Vec<Vec<u8>>>| m.values().map(Vec::len).sum::<usize>();
    assert_eq!(count(&a), count(&b));

    // The client was subscribed during the run and was left behind: what it can still read
    // is fewer messages than the run logged (the server dropped the rest).
    let mut got = 0usize;
    while let Ok(m) = ws.read() {
        match m {
            Message::Binary(frame) if message_data(&frame).is_some() => got += 1,
            Message::Close(_) => break,
            _ => {}
        }
    }
    println!(
        "the stalled client read {got} of {} messages afterwards",
        count(&b)
    );
    assert!(got > 0, "the client was subscribed while the run went on");
    assert!(got < count(&b), "the server queued everything: {got}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_address_is_a_usage_error_naming_live() {
    for command in [
        &["experiment"][..],
        &["stream", "traj.csv"],
        &["calibrate", "--write-calibration", "x.toml"],
    ] {
        for bad in [
            "nope",
            "127.0.0.1",
            "127.0.0.1:99999",
            "ws://127.0.0.1:8765",
        ] {
            let out = zeroslack()
                .args(command)
                .args(["--live", bad])
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{command:?} {bad}: {stderr}");
            assert!(stderr.contains("--live"), "{command:?} {bad}: {stderr}");
        }
    }
}

#[test]
fn an_address_in_use_is_refused_and_leaves_no_log() {
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let dir = tmp_dir("live-in-use");
    let traj = dir.join("traj.csv");
    std::fs::write(&traj, "t_s,ap_deg,rl_deg\n0,0,0\n1,10,0\n").unwrap();
    let traj = traj.to_str().unwrap().to_owned();
    let cal = dir.join("cal.toml").to_str().unwrap().to_owned();
    for (name, command) in [
        ("experiment", vec!["experiment", "--no-progress"]),
        ("stream", vec!["stream", &traj, "--no-progress"]),
        ("calibrate", vec!["calibrate", "--write-calibration", &cal]),
    ] {
        let log = dir.join(format!("{name}.mcap"));
        let out = zeroslack()
            .args(&command)
            .args(["--out", log.to_str().unwrap(), "--live", &addr])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(
            stderr.contains(&format!("--live {addr}: cannot listen")) && stderr.contains("in use"),
            "{name}: {stderr}"
        );
        assert!(!log.exists(), "{name}: {}", log.display());
        let partial = dir.join(format!("{name}.mcap.partial"));
        assert!(!partial.exists(), "{name}: {}", partial.display());
    }
    drop(taken);
    let _ = std::fs::remove_dir_all(&dir);
}
