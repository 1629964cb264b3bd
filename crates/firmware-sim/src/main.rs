//! `firmware-sim`: the standalone simulated board (firmware + plant) for a host to connect to.
//!
//! ```text
//! firmware-sim --listen 127.0.0.1:7373            board on TCP, tracker on port + 1
//! firmware-sim --pty --tracker-pty                board and tracker on pseudo-terminals
//! firmware-sim --listen 127.0.0.1:7373 --speed 10 ten times real time
//! firmware-sim --plant my-plant.toml              another world
//! firmware-sim --catheter b.toml --catheter none  at each release, the next catheter
//! firmware-sim --print-default-plant              the default plant file
//! ZEROSLACK_TOKEN=secret firmware-sim --listen 0.0.0.0:7373   reachable from other machines
//! firmware-sim --listen 0.0.0.0:7373 --token-file /etc/zeroslack/token
//! firmware-sim --pil /tmp/board                   plant behind a QEMU board image (run in /tmp/board)
//! ```
//!
//! The board listens on loopback unless told otherwise; on any other address it requires a
//! pre-shared token, read from `--token-file` or the environment variable `ZEROSLACK_TOKEN`
//! (never from a flag, which any user sees in `ps`); hosts present it with the same variable.
//!
//! See [`firmware_sim::server`] for pacing and hosts, [`firmware_sim::tracker_server`] for the
//! tracker's line format. Exit status: 0 on a clean stop, 1 when the server fails, 2 for bad
//! arguments or a bad plant file.

#![forbid(unsafe_code)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use std::time::Duration;

use firmware_sim::pil::PilServer;
use firmware_sim::plant::{FrontConfig, PlantConfig, default_toml};
use firmware_sim::server::{BoardPort, Pty, Server, ServerConfig};
use firmware_sim::tracker_server::TrackerPort;

/// The simulated motor board of the zero-slack ICE manipulator, served to one host at a time.
#[derive(Debug, Parser)]
#[command(name = "firmware-sim", version)]
struct Args {
    /// Serve the board over TCP at this address (loopback unless another address is given).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:7373")]
    listen: String,
    /// Serve the board on a new pseudo-terminal instead of TCP; its path is printed.
    #[arg(long)]
    pty: bool,
    /// Serve the EM tracker over TCP at this address (default: the board's port + 1).
    #[arg(long, value_name = "ADDR")]
    tracker_listen: Option<String>,
    /// Serve the EM tracker on a new pseudo-terminal; its path is printed.
    #[arg(long, conflicts_with = "tracker_listen")]
    tracker_pty: bool,
    /// Simulated seconds per wall-clock second (1 = real time); with `--pil`, at most that
    /// (the emulated board may be slower).
    #[arg(long, value_name = "FACTOR", default_value_t = 1.0)]
    speed: f64,
    /// The plant file (TOML); default: the built-in plant (`--print-default-plant`).
    #[arg(long, value_name = "FILE")]
    plant: Option<PathBuf>,
    /// A catheter file (the front portion's sections of a plant file) the bench attaches
    /// after a release, in turn after the plant's own, cycling; `none` leaves none attached.
    /// Repeatable.
    #[arg(long, value_name = "FILE")]
    catheter: Vec<PathBuf>,
    /// Print the default plant file and exit.
    #[arg(long)]
    print_default_plant: bool,
    /// File holding the pre-shared token TCP hosts must present (first line; default: the
    /// environment variable ZEROSLACK_TOKEN). Required to listen on a non-loopback address.
    #[arg(long, value_name = "FILE")]
    token_file: Option<PathBuf>,
    /// Processor-in-the-loop: be the plant behind a board image's motor port, the files
    /// `pil-to-board` (samples, created afresh) and `pil-to-plant` (a named pipe, created if
    /// missing) in DIR (start QEMU in DIR), one tick per exchange; the tracker is served as
    /// with `--listen`.
    #[arg(long, value_name = "DIR", conflicts_with = "pty")]
    pil: Option<PathBuf>,
    /// With `--pil`: stop after this many ticks (default: when the board stops answering).
    #[arg(long, value_name = "TICKS", requires = "pil")]
    pil_ticks: Option<u32>,
}

/// The token from `--token-file` or `ZEROSLACK_TOKEN`, if any; an empty one is refused.
fn token(file: Option<&std::path::Path>) -> Result<Option<String>, String> {
    let token = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("--token-file {}: {e}", path.display()))?;
            let line = text.lines().next().unwrap_or("").trim().to_owned();
            if line.is_empty() {
                return Err(format!(
                    "--token-file {}: the file is empty",
                    path.display()
                ));
            }
            Some(line)
        }
        None => std::env::var("ZEROSLACK_TOKEN")
            .ok()
            .map(|t| t.trim().to_owned())
            .filter(|t| !t.is_empty()),
    };
    if token
        .as_ref()
        .is_some_and(|t| t.len() > 200 || t.contains(char::is_whitespace))
    {
        return Err("the token must be at most 200 characters without spaces".to_owned());
    }
    Ok(token)
}

/// The tracker's default address: the board's host with the port + 1.
fn tracker_default(board: &str) -> Result<String, String> {
    let addr: SocketAddr = board
        .parse()
        .map_err(|e| format!("--listen {board}: {e} (give IP:PORT)"))?;
    let port = addr
        .port()
        .checked_add(1)
        .ok_or_else(|| format!("--listen {board}: no port after {}", addr.port()))?;
    Ok(SocketAddr::new(addr.ip(), port).to_string())
}

fn run(args: Args) -> Result<(), (u8, String)> {
    let usage = |m: String| (2u8, m);
    let failed = |m: String| (1u8, m);
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(usage(format!(
            "--speed {}: must be a number > 0",
            args.speed
        )));
    }
    let plant = match &args.plant {
        Some(path) => PlantConfig::load(path).map_err(|e| usage(e.to_string()))?,
        None => PlantConfig::default(),
    };
    let mut catheters = Vec::new();
    for path in &args.catheter {
        catheters.push(if path.as_os_str() == "none" {
            None
        } else {
            let front = FrontConfig::load(path).map_err(|e| usage(e.to_string()))?;
            front
                .on(&plant)
                .validate()
                .map_err(|e| usage(format!("{}: {e}", path.display())))?;
            Some(front)
        });
    }
    let token = token(args.token_file.as_deref()).map_err(usage)?;
    if !args.pty {
        let addr: SocketAddr = args
            .listen
            .parse()
            .map_err(|e| usage(format!("--listen {}: {e} (give IP:PORT)", args.listen)))?;
        if !addr.ip().is_loopback() && token.is_none() {
            return Err(usage(format!(
                "--listen {addr}: not a loopback address, so hosts must present a pre-shared \
                 token: set ZEROSLACK_TOKEN or give --token-file"
            )));
        }
    }
    let config = ServerConfig {
        plant,
        speed: args.speed,
        token,
        catheters,
        ..ServerConfig::default()
    };
    if let Some(dir) = &args.pil {
        let tracker = match &args.tracker_listen {
            Some(a) => a.clone(),
            None => tracker_default(&args.listen).map_err(usage)?,
        };
        let tracker = TrackerPort::bind(&tracker)
            .map_err(|e| failed(format!("cannot listen on {tracker} (tracker): {e}")))?;
        let server = PilServer::open(
            dir,
            config.plant.clone(),
            tracker,
            1000,
            Duration::from_secs(10),
        )
        .map_err(|e| failed(format!("--pil {}: {e}", dir.display())))?;
        if let Some(a) = server.tracker().local_addr() {
            println!("firmware-sim: tracker on tcp://{a}");
        }
        println!(
            "firmware-sim: plant in the loop of the board whose motor port is in {}",
            dir.display()
        );
        return server
            .run(args.pil_ticks, args.speed)
            .map_err(|e| failed(e.to_string()));
    }
    let board = if args.pty {
        BoardPort::Pty(Pty::open().map_err(|e| failed(format!("cannot open a pty: {e}")))?)
    } else {
        BoardPort::bind(&args.listen)
            .map_err(|e| failed(format!("cannot listen on {}: {e}", args.listen)))?
    };
    let tracker = if args.tracker_pty {
        TrackerPort::pty().map_err(|e| failed(format!("cannot open a pty: {e}")))?
    } else {
        let addr = match &args.tracker_listen {
            Some(a) => a.clone(),
            None => tracker_default(&args.listen).map_err(usage)?,
        };
        TrackerPort::bind(&addr)
            .map_err(|e| failed(format!("cannot listen on {addr} (tracker): {e}")))?
    };
    let server = Server::new(config, board, tracker).map_err(|e| usage(e.to_string()))?;
    match (server.local_addr(), server.pty_path()) {
        (Some(a), _) => println!("firmware-sim: board on tcp://{a}"),
        (None, Some(p)) => println!("firmware-sim: board on {}", p.display()),
        (None, None) => {}
    }
    match (server.tracker().local_addr(), server.tracker().pty_path()) {
        (Some(a), _) => println!("firmware-sim: tracker on tcp://{a}"),
        (None, Some(p)) => println!("firmware-sim: tracker on {}", p.display()),
        (None, None) => {}
    }
    println!("firmware-sim: speed {}x real time", args.speed);
    server.run().map_err(|e| failed(e.to_string()))?;
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.print_default_plant {
        print!("{}", default_toml());
        return ExitCode::SUCCESS;
    }
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, message)) => {
            eprintln!("firmware-sim: {message}");
            ExitCode::from(code)
        }
    }
}
