//! `rendezvous view`: the live view. Subscribes to a running system (or a
//! replay), turns every message into the Foxglove channels of
//! [`crate::visual`] (the same ones the recorder writes) and serves them
//! to the Foxglove app over its WebSocket protocol
//! (`foxglove.websocket.v1`, the `foxglove` crate's server).
//!
//! With `--lab` it serves `wss://` with the lab's view certificate and
//! admits only clients that present the lab's token; without, it binds
//! this machine's loopback unless `--host` says otherwise. Either way a
//! browser page of an unknown origin is refused (`crate::ws_proxy`).
//!
//! It is its own process and never holds the run up: Zenoh's callback
//! only hands each sample to a bounded queue (a full queue drops the
//! sample and counts it), images are skipped while the queue is behind,
//! and the server drops the oldest messages of a slow client. It says
//! what it dropped every 10 s and when it stops.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, Context as _, Result};
use protocol::transport::{shutdown_requested, ConnectArgs, ZenohContext};

use crate::record::{now_ns, ViewArgs};
use viewing::message::AnyMessage;
use viewing::visual::Visualizer;

/// Samples waiting between Zenoh and the view; more are dropped.
const QUEUE: usize = 4096;
/// Waiting samples above which images are skipped.
const PRESSURE: usize = 256;

/// `rendezvous view`.
#[derive(Debug, Clone, clap::Args)]
pub struct ViewOptions {
    /// Address the WebSocket server listens on: `0.0.0.0` for the LAN.
    /// Default: 127.0.0.1, or 0.0.0.0 with `--lab` (`wss://` and the lab's
    /// token).
    #[arg(long)]
    pub host: Option<String>,
    /// A browser origin allowed to connect, beyond this machine's pages
    /// and the Foxglove app (`https://app.foxglove.dev`); `*` for any
    /// (repeat for several).
    #[arg(long, value_name = "ORIGIN")]
    pub allow_origin: Vec<String>,
    /// Its port (Foxglove's default is 8765; 0 picks a free one).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Join a lab LAN with its operator's credentials
    /// (`<lab>/clients/operator.json5`).
    #[arg(long, value_name = "DIR", conflicts_with = "zenoh_config")]
    pub lab: Option<PathBuf>,
    /// With `--lab`: the lab's read-only observer credentials instead
    /// (`<lab>/clients/observer.json5`); the view is then no operator's
    /// console (agents with `--require-operator` do not drive for it).
    #[arg(long, requires = "lab")]
    pub observer: bool,
    /// Messages per second at most on each channel (a lockstep run makes
    /// hundreds of frames a second; a screen shows 60); 0 for all.
    #[arg(long, default_value_t = 60.0)]
    pub max_hz: f64,
    /// Write the bound port to this file once serving (for scripts).
    #[arg(long)]
    pub port_file: Option<PathBuf>,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// What the view has done, for its reports.
#[derive(Debug, Default)]
struct Stats {
    received: AtomicU64,
    dropped: AtomicU64,
}

impl Stats {
    /// Subscribes to what the view draws (not the commands, whose values
    /// the status repeats, the actuation or node statuses: a subscriber
    /// costs the router a copy of every message it matches). Zenoh's
    /// callback only hands each sample on, with its arrival time; a full
    /// queue drops it, counted.
    async fn subscribe(
        self: &Arc<Self>,
        session: &zenoh::Session,
        keys: &protocol::Keys,
    ) -> Result<(Vec<zenoh::pubsub::Subscriber<()>>, Receiver)> {
        let (tx, rx) = tokio::sync::mpsc::channel::<(Vec<u8>, u64)>(QUEUE);
        let mut subscribers = Vec::new();
        for key in [
            keys.world_state(),
            keys.all_camera_points(),
            keys.all_camera_images(),
            keys.controller_status(),
            keys.all_unit_status(),
        ] {
            let (counting, tx) = (self.clone(), tx.clone());
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |s| {
                    counting.received.fetch_add(1, Ordering::Relaxed);
                    let sample = (s.payload().to_bytes().into_owned(), now_ns());
                    if tx.try_send(sample).is_err() {
                        counting.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .await
                .zenoh_context(format_args!("subscribe {key}"))?;
            subscribers.push(sub);
        }
        Ok((subscribers, rx))
    }
}

/// The samples waiting for the view, with their arrival times.
type Receiver = tokio::sync::mpsc::Receiver<(Vec<u8>, u64)>;

/// The view's Foxglove channels, one per topic, made when first used.
struct Channels {
    ctx: Arc<foxglove::Context>,
    channels: std::collections::HashMap<String, Arc<foxglove::RawChannel>>,
    sinks_checked: std::time::Instant,
}

impl Channels {
    /// Channels nobody subscribed to are not encoded (a new topic is, once,
    /// so that it is advertised); looked at every 100 ms.
    fn skip_unwanted(&mut self, vis: &mut Visualizer) {
        if self.sinks_checked.elapsed() < Duration::from_millis(100) {
            return;
        }
        self.sinks_checked = std::time::Instant::now();
        vis.set_unwanted(
            self.channels
                .iter()
                .filter(|(_, ch)| !ch.has_sinks())
                .map(|(topic, _)| topic.clone())
                .collect(),
        );
    }

    /// One message's Foxglove messages logged on their channels.
    fn log(&mut self, outs: Vec<viewing::visual::Output>) -> Result<()> {
        for out in outs {
            let ch = match self.channels.get(&out.topic) {
                Some(ch) => ch.clone(),
                None => {
                    let ch = self
                        .ctx
                        .channel_builder(out.topic.clone())
                        .message_encoding(out.encoding.clone())
                        .schema(out.schema.clone())
                        .build_raw()
                        .map_err(|e| anyhow!("channel {}: {e}", out.topic))?;
                    self.channels.insert(out.topic.clone(), ch.clone());
                    ch
                }
            };
            let meta = foxglove::PartialMetadata {
                log_time: Some(out.log_time_ns),
            };
            ch.log_with_meta(&out.data, meta);
        }
        Ok(())
    }
}

/// The view's report line.
fn say(stats: &Stats, vis: &Visualizer, invalid: u64, clients: usize) {
    let c = vis.counts();
    eprintln!(
        "view: {} messages received, {} dropped at the queue, {} undecodable, \
         {} Foxglove messages, {} images, {} images dropped under pressure, {} clients",
        stats.received.load(Ordering::Relaxed),
        stats.dropped.load(Ordering::Relaxed),
        invalid,
        c.outputs,
        c.images,
        c.images_dropped,
        clients
    );
}

/// The door of `--lab` (`wss://`, the lab's token) or of a plain view,
/// and the host it listens on: a plain view on anything but a loopback
/// address is open to whoever reaches it, which is said.
fn door(o: &ViewOptions) -> Result<(crate::ws_proxy::Door, String)> {
    let gate = |token| viewing::handshake::Gate {
        token,
        origins: o.allow_origin.clone(),
    };
    match &o.lab {
        Some(lab) => {
            let (credentials, token) = crate::lab_folder::view_identity(lab)?;
            let tls = crate::ws_proxy::tls(&credentials)
                .with_context(|| format!("--lab {}", lab.display()))?;
            let host = o.host.clone().unwrap_or_else(|| "0.0.0.0".into());
            Ok((
                crate::ws_proxy::Door {
                    tls: Some(tls),
                    gate: gate(Some(token)),
                },
                host,
            ))
        }
        None => {
            let host = o.host.clone().unwrap_or_else(|| "127.0.0.1".into());
            let loopback = host == "localhost"
                || host
                    .parse::<std::net::IpAddr>()
                    .is_ok_and(|ip| ip.is_loopback());
            if !loopback {
                eprintln!(
                    "view: warning: serving on {host} without --lab: anyone who reaches this \
                     machine can read the run (no TLS, no token); --lab LAB serves wss:// with the lab's token"
                );
            }
            Ok((
                crate::ws_proxy::Door {
                    tls: None,
                    gate: gate(None),
                },
                host,
            ))
        }
    }
}

/// The WebSocket server on `--host`/`--port`, its port written to
/// `--port-file`: the SDK's server on a loopback port of its own, behind
/// the handshake proxy on the public one (every Foxglove client's
/// subprotocol name, TLS and the token in a lab: `crate::ws_proxy`).
async fn serve(
    o: &ViewOptions,
    ctx: &Arc<foxglove::Context>,
    keys: &protocol::Keys,
) -> Result<foxglove::WebSocketServerHandle> {
    let (door, host) = door(o)?;
    let server = foxglove::WebSocketServer::new()
        .name(format!("rendezvous {}", keys.namespace()))
        .context(ctx)
        .bind("127.0.0.1", 0)
        .start()
        .await
        .map_err(|e| anyhow!("Foxglove WebSocket server on 127.0.0.1: {e}"))?;
    let listener = tokio::net::TcpListener::bind((host.as_str(), o.port))
        .await
        .with_context(|| format!("the view's port {host}:{} (--host, --port)", o.port))?;
    let port = listener.local_addr()?.port();
    let url = match (&door.tls, &o.lab) {
        (Some(_), Some(lab)) => format!(
            "wss://{host}:{port}/?token=<{}> (trust the lab's ca/ca.pem)",
            lab.join(lab::VIEW_TOKEN).display()
        ),
        _ => format!("ws://{host}:{port}"),
    };
    tokio::spawn(crate::ws_proxy::serve(
        listener,
        server.port(),
        Arc::new(door),
    ));
    eprintln!(
        "view: serving {} on {url} (Foxglove: Open connection -> Foxglove WebSocket)",
        keys.namespace(),
    );
    if let Some(f) = &o.port_file {
        std::fs::write(f, port.to_string())
            .with_context(|| format!("--port-file {}", f.display()))?;
    }
    Ok(server)
}

/// Serves the live view until told to stop.
pub fn view(mut o: ViewOptions) -> Result<()> {
    if let Some(lab) = &o.lab {
        o.connect.zenoh_config = Some(match o.observer {
            true => crate::lab_folder::observer_config(lab)?,
            false => crate::lab_folder::operator_config(lab)?,
        });
    }
    anyhow::ensure!(
        o.max_hz >= 0.0 && o.max_hz.is_finite(),
        "--max-hz must be 0 or more (0: every message)"
    );
    let options = viewing::visual::Options {
        max_hz: o.max_hz,
        ..o.view.options()?
    };
    let connect = o.connect.clone();
    protocol::transport::run_node(&connect, |session, keys| async move {
        let ctx = foxglove::Context::new();
        let server = serve(&o, &ctx, &keys).await?;
        let stats = Arc::new(Stats::default());
        let (subscribers, mut rx) = stats.subscribe(&session, &keys).await?;
        // An operator's console: agents with `--require-operator` drive
        // only while one is alive.
        let _console = match o.observer {
            true => None,
            false => Some(
                session
                    .liveliness()
                    .declare_token(keys.console(&session.zid().to_string()))
                    .await
                    .zenoh_context("the console's liveliness token")?,
            ),
        };
        let mut vis = Visualizer::new(options);
        let mut channels = Channels {
            ctx,
            channels: Default::default(),
            sinks_checked: std::time::Instant::now(),
        };
        let mut invalid = 0u64;
        let stop = shutdown_requested(o.exit_with_parent);
        tokio::pin!(stop);
        let mut report = tokio::time::interval(Duration::from_secs(10));
        report.tick().await;
        loop {
            let (bytes, t) = tokio::select! {
                _ = &mut stop => break,
                _ = report.tick() => {
                    say(&stats, &vis, invalid, server.client_count());
                    continue;
                }
                m = rx.recv() => match m {
                    Some(m) => m,
                    None => break,
                },
            };
            let Ok(msg) = AnyMessage::decode(&bytes) else {
                invalid += 1;
                continue;
            };
            let pressure = rx.len() > PRESSURE;
            channels.skip_unwanted(&mut vis);
            channels.log(vis.on_message(&msg, t, pressure))?;
        }
        say(&stats, &vis, invalid, server.client_count());
        drop(subscribers);
        server.stop().wait().await;
        Ok(())
    })
}
