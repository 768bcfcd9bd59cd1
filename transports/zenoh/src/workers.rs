//! Tuning workers on Zenoh. A worker declares a liveliness token `worker/<id>` and answers
//! requests on `worker/<id>/evaluate`; the tuner's [`WorkerPool`] splits each batch into
//! chunks, sends every chunk to an idle live worker, and sends it again elsewhere when that
//! worker's token goes (killed, or hung past the lease) or its request times out. Results
//! are put back in batch order, and an evaluation depends on nothing but the objective and
//! the candidate, so the run is the same whichever worker answers.

use crate::session::ZenohError;
use it2track_services::tune::objective::{Evaluation, Objective, Trial};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::handlers::CallbackDrop;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

const TOKENS: &str = "worker/*";
const VERSION: &str = env!("CARGO_PKG_VERSION");

fn evaluate_key(worker: &str) -> String {
    format!("worker/{worker}/evaluate")
}

/// What identifies an objective across hosts: this build's version and every value the
/// objective holds (a float's `Debug` form round-trips exactly).
pub fn fingerprint(objective: &Objective) -> String {
    let digest = Sha256::digest(format!("it2track {VERSION}\n{objective:?}"));
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

#[derive(Serialize, Deserialize)]
struct Request {
    version: String,
    fingerprint: String,
    trials: Vec<Trial>,
}

#[derive(Serialize, Deserialize)]
enum Reply {
    Evaluated(Vec<Evaluation>),
    /// Built from another objective or version; nothing was evaluated.
    Refused(String),
    /// The evaluation itself failed, as it would have in process.
    Failed(String),
}

fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    bincode::serde::encode_to_vec(value, bincode::config::standard()).expect("plain data encodes")
}

fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    bincode::serde::decode_from_slice(bytes, bincode::config::standard())
        .map(|(v, _)| v)
        .map_err(|e| e.to_string())
}

fn declare_error(what: &str) -> impl FnOnce(zenoh::Error) -> ZenohError + '_ {
    move |e| ZenohError::Declare {
        what: what.to_string(),
        problem: e.to_string(),
    }
}

/// Serves evaluations until `stop` is set: one request at a time, each evaluated by
/// `evaluate` (which may use every core). Calls `served` after each request with its
/// number of candidates, or the reason it was refused.
pub fn serve(
    session: &Session,
    fingerprint: &str,
    stop: &AtomicBool,
    mut evaluate: impl FnMut(&[Trial]) -> Result<Vec<Evaluation>, String>,
    mut served: impl FnMut(Result<usize, &str>),
) -> Result<(), ZenohError> {
    let id = session.zid().to_string();
    let queryable = session
        .declare_queryable(evaluate_key(&id))
        .wait()
        .map_err(declare_error("the evaluation queryable"))?;
    let _token = session
        .liveliness()
        .declare_token(format!("worker/{id}"))
        .wait()
        .map_err(declare_error("the worker's liveliness token"))?;
    while !stop.load(Ordering::SeqCst) {
        let Ok(Some(query)) = queryable.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let reply = match query.payload().map(|p| decode::<Request>(&p.to_bytes())) {
            None => Reply::Refused("a request without a payload".into()),
            Some(Err(e)) => Reply::Refused(format!("an unreadable request: {e}")),
            Some(Ok(r)) if r.version != VERSION => Reply::Refused(format!(
                "the request comes from it2track {}, this worker is {VERSION}",
                r.version
            )),
            Some(Ok(r)) if r.fingerprint != fingerprint => Reply::Refused(format!(
                "the request's objective {} is not this worker's {fingerprint}: start the worker with the tuner's config",
                r.fingerprint
            )),
            Some(Ok(r)) => match evaluate(&r.trials) {
                Ok(evaluations) => Reply::Evaluated(evaluations),
                Err(e) => Reply::Failed(e),
            },
        };
        match &reply {
            Reply::Evaluated(e) => served(Ok(e.len())),
            Reply::Refused(why) | Reply::Failed(why) => served(Err(why)),
        }
        // The tuner may have given up on this request; that is not this worker's failure.
        let _ = query.reply(query.key_expr().clone(), encode(&reply)).wait();
    }
    Ok(())
}

#[derive(Debug, thiserror::Error)]
pub enum PoolError {
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    #[error("no tuning worker left ({0}); waited {1:.1} s for one")]
    NoWorker(String, f64),
    #[error("worker {worker}: {problem}")]
    Failed { worker: String, problem: String },
}

enum Event {
    Up(String),
    Down(String),
    Reply(u64, Result<Vec<u8>, String>),
    /// The request's replies are over (all received, or its timeout passed).
    Finished(u64),
}

#[derive(Default)]
struct Worker {
    alive: bool,
    busy: Option<u64>,
    refused: Option<String>,
    evaluations: u64,
    first_seen: Option<Instant>,
}

/// One worker's line in the progress report.
pub struct WorkerStatus {
    pub id: String,
    pub alive: bool,
    pub evaluations: u64,
    pub per_s: f64,
}

/// The tuner's side: live workers, found by their liveliness tokens.
pub struct WorkerPool {
    session: Session,
    events: mpsc::Receiver<Event>,
    sender: mpsc::Sender<Event>,
    _tokens: zenoh::pubsub::Subscriber<()>,
    workers: BTreeMap<String, Worker>,
    fingerprint: String,
    timeout: Duration,
    wait: Duration,
    next_request: u64,
    resent: u64,
}

impl WorkerPool {
    pub fn new(
        session: Session,
        fingerprint: String,
        timeout: Duration,
        wait: Duration,
    ) -> Result<WorkerPool, ZenohError> {
        let (sender, events) = mpsc::channel();
        let tokens = {
            let sender = sender.clone();
            session
                .liveliness()
                .declare_subscriber(TOKENS)
                .history(true)
                .callback(move |sample| {
                    let id = sample
                        .key_expr()
                        .as_str()
                        .rsplit('/')
                        .next()
                        .unwrap_or_default()
                        .to_string();
                    let _ = sender.send(match sample.kind() {
                        SampleKind::Put => Event::Up(id),
                        SampleKind::Delete => Event::Down(id),
                    });
                })
                .wait()
                .map_err(declare_error("the workers' liveliness subscriber"))?
        };
        Ok(WorkerPool {
            session,
            events,
            sender,
            _tokens: tokens,
            workers: BTreeMap::new(),
            fingerprint,
            timeout,
            wait,
            next_request: 0,
            resent: 0,
        })
    }

    /// Requests sent again because their worker died, hung, timed out or refused.
    pub fn resent(&self) -> u64 {
        self.resent
    }

    pub fn status(&self) -> Vec<WorkerStatus> {
        self.workers
            .iter()
            .map(|(id, w)| WorkerStatus {
                id: id.clone(),
                alive: w.alive && w.refused.is_none(),
                evaluations: w.evaluations,
                per_s: w.first_seen.map_or(0.0, |t| {
                    w.evaluations as f64 / t.elapsed().as_secs_f64().max(1e-9)
                }),
            })
            .collect()
    }

    fn usable(&self) -> impl Iterator<Item = (&String, &Worker)> {
        self.workers
            .iter()
            .filter(|(_, w)| w.alive && w.refused.is_none())
    }

    /// Why no worker can be used: the refusals, or that none is alive.
    fn none_left(&self, waited: Duration) -> PoolError {
        let refusals: Vec<String> = self
            .workers
            .iter()
            .filter_map(|(id, w)| w.refused.as_ref().map(|r| format!("{id} refused: {r}")))
            .collect();
        let why = if refusals.is_empty() {
            "none is alive".to_string()
        } else {
            refusals.join("; ")
        };
        PoolError::NoWorker(why, waited.as_secs_f64())
    }

    fn send(&mut self, worker: &str, trials: &[Trial]) -> Result<u64, ZenohError> {
        let request = self.next_request;
        self.next_request += 1;
        let payload = encode(&Request {
            version: VERSION.into(),
            fingerprint: self.fingerprint.clone(),
            trials: trials.to_vec(),
        });
        let replies = self.sender.clone();
        let finished = self.sender.clone();
        self.session
            .get(evaluate_key(worker))
            .payload(payload)
            .timeout(self.timeout)
            .with(CallbackDrop {
                callback: move |reply: zenoh::query::Reply| {
                    let bytes = match reply.result() {
                        Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                        Err(e) => Err(format!("{:?}", e.payload().try_to_string())),
                    };
                    let _ = replies.send(Event::Reply(request, bytes));
                },
                drop: move || {
                    let _ = finished.send(Event::Finished(request));
                },
            })
            .wait()
            .map_err(declare_error("an evaluation request"))?;
        Ok(request)
    }

    /// Frees the worker busy with `request`, also one of an earlier batch; true if there was one.
    fn release(&mut self, request: u64) -> bool {
        self.workers
            .values_mut()
            .find(|w| w.busy == Some(request))
            .map(|w| w.busy = None)
            .is_some()
    }

    /// Scores `batch` on the live workers, in batch order.
    pub fn evaluate(&mut self, batch: &[Trial]) -> Result<Vec<Evaluation>, PoolError> {
        let usable = self.usable().count().max(1);
        let size = batch.len().div_ceil(2 * usable).max(1);
        let chunks: Vec<&[Trial]> = batch.chunks(size).collect();
        let mut results: Vec<Option<Vec<Evaluation>>> = vec![None; chunks.len()];
        let mut pending: VecDeque<usize> = (0..chunks.len()).collect();
        let mut requests: HashMap<u64, (String, usize)> = HashMap::new();
        let mut idle_since: Option<Instant> = None;
        while results.iter().any(Option::is_none) {
            let idle: Vec<String> = self
                .usable()
                .filter(|(_, w)| w.busy.is_none())
                .map(|(id, _)| id.clone())
                .collect();
            for id in idle {
                let Some(chunk) = pending.pop_front() else {
                    break;
                };
                let request = self.send(&id, chunks[chunk])?;
                requests.insert(request, (id.clone(), chunk));
                self.workers.entry(id).or_default().busy = Some(request);
            }
            let busy = self.workers.values().any(|w| w.busy.is_some());
            if self.usable().next().is_none() && !busy {
                let since = *idle_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= self.wait {
                    return Err(self.none_left(since.elapsed()));
                }
            } else {
                idle_since = None;
            }
            let Ok(event) = self.events.recv_timeout(Duration::from_millis(100)) else {
                continue;
            };
            match event {
                Event::Up(id) => {
                    let worker = self.workers.entry(id).or_default();
                    worker.alive = true;
                    worker.first_seen.get_or_insert_with(Instant::now);
                }
                Event::Down(id) => {
                    let worker = self.workers.entry(id).or_default();
                    worker.alive = false;
                    if let Some(request) = worker.busy.take() {
                        let (_, chunk) = requests[&request];
                        if results[chunk].is_none() {
                            pending.push_back(chunk);
                            self.resent += 1;
                        }
                    }
                }
                Event::Reply(request, bytes) => {
                    self.release(request);
                    let Some((id, chunk)) = requests.get(&request).cloned() else {
                        continue;
                    };
                    let worker = self.workers.entry(id.clone()).or_default();
                    let reply = bytes.and_then(|b| decode::<Reply>(&b));
                    match reply {
                        Ok(Reply::Evaluated(e)) if e.len() == chunks[chunk].len() => {
                            worker.evaluations += e.len() as u64;
                            results[chunk].get_or_insert(e);
                        }
                        Ok(Reply::Failed(problem)) => {
                            return Err(PoolError::Failed {
                                worker: id,
                                problem,
                            })
                        }
                        other => {
                            worker.refused = Some(match other {
                                Ok(Reply::Refused(why)) => why,
                                Ok(_) => "a reply with the wrong number of evaluations".into(),
                                Err(e) => format!("an unreadable reply: {e}"),
                            });
                            if results[chunk].is_none() && !pending.contains(&chunk) {
                                pending.push_back(chunk);
                                self.resent += 1;
                            }
                        }
                    }
                }
                Event::Finished(request) => {
                    // Over without a reply: timed out, or the worker went away.
                    let unanswered = self.release(request);
                    if let Some(&(_, chunk)) = requests.get(&request) {
                        if unanswered && results[chunk].is_none() && !pending.contains(&chunk) {
                            pending.push_back(chunk);
                            self.resent += 1;
                        }
                    }
                }
            }
        }
        Ok(results.into_iter().flatten().flatten().collect())
    }
}
