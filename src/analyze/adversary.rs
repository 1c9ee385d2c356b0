//! `analyze adversary` (issue 19 §1): how predictable a patrol is to an intruder, measured.
//!
//! The game (docs/adversary.md has the definitions in full): an intruder at a point of the
//! guarded contour must stay unseen — no vehicle within the sensor range — for a dwell of `D`
//! seconds. It has watched the patrol for the first `T_obs` seconds and then picks the start
//! of its dwell. Its success rate is scored (a) picking at random (oblivious) and (b) picking
//! the first start its predictor says is safe; the advantage (b) − (a) is how much the
//! prediction is worth. Everything is sampled on the fleet's plan clock every `dt` seconds.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::contour::Station;
use crate::plan::Plan;
use crate::timing::warp::Warp;

pub mod flight;
pub mod predict;
mod table;
pub mod visits;

/// The game's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Game {
    /// Time the intruder must stay unseen (s).
    pub dwell_s: f64,
    /// A vehicle within this distance sees the intruder (m).
    pub range_m: f64,
    /// How long the intruder watched before it acts (s).
    pub observe_s: f64,
    /// Sampling step (s).
    pub dt: f64,
}

/// Positions of every vehicle at every step: `fleet[v][i]` at t = i·dt.
pub type Tracks = Vec<Vec<Vector3<f64>>>;

/// The fleet's plans sampled every `dt` over `[0, t_end]` (plan clocks together).
pub fn sample_plans(plans: &[Plan], dt: f64, t_end: f64) -> Tracks {
    let n = (t_end / dt).floor() as usize + 1;
    plans
        .iter()
        .map(|p| (0..n).map(|i| p.sample(i as f64 * dt).pos).collect())
        .collect()
}

/// The fleet as it flies its plans: read at the schedule's plan time W(t) when it has one,
/// every `dt` of real time, until the shortest plan's end is first reached.
pub fn sample_fleet(plans: &[Plan], warp: Option<&Warp>, dt: f64) -> Tracks {
    let end = plans
        .iter()
        .map(Plan::duration)
        .fold(f64::INFINITY, f64::min);
    let Some(w) = warp else {
        return sample_plans(plans, dt, end);
    };
    let last = w.reach(end);
    let n = ((last / dt).ceil() as usize).min(10_000_000);
    let times: Vec<f64> = (0..=n)
        .map(|i| w.plan_time(i as f64 * dt).min(end))
        .collect();
    plans
        .iter()
        .map(|pl| times.iter().map(|&t| pl.sample(t).pos).collect())
        .collect()
}

/// `points` intruder positions spread along the contour: a uniform segment between adjacent
/// stations (the last to the first too on a `closed` contour), a uniform point on it (seeded,
/// so a run repeats).
pub fn intruder_points(
    stations: &[Station],
    closed: bool,
    points: usize,
    seed: u64,
) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = stations.len();
    if n < 2 {
        return stations.iter().map(|s| s.position).take(points).collect();
    }
    let segments = if closed { n } else { n - 1 };
    (0..points)
        .map(|_| {
            let k = rng.gen_range(0..segments);
            let (a, b) = (stations[k].position, stations[(k + 1) % n].position);
            let u: f64 = rng.gen();
            a + (b - a) * u
        })
        .collect()
}

/// Whether point `x` is seen at each step: some vehicle within `range`.
pub fn seen_by(x: &Vector3<f64>, fleet: &Tracks, range: f64) -> Vec<bool> {
    let n = fleet.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|i| fleet.iter().any(|v| (v[i] - x).norm() <= range))
        .collect()
}

/// `free[i]`: unseen at every step of `i ..= i + d`.
fn free_windows(seen: &[bool], d: usize) -> Vec<bool> {
    let n = seen.len();
    let mut out = vec![false; n.saturating_sub(d)];
    let mut run = 0; // unseen steps ending at j
    let mut unseen_from = vec![0usize; n];
    for (j, &s) in seen.iter().enumerate() {
        run = if s { 0 } else { run + 1 };
        unseen_from[j] = run;
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = unseen_from[i + d] > d;
    }
    out
}

/// The oblivious intruder's success at one point: the share of starts in `from..` whose dwell
/// of `d` steps is unseen (0 when no start fits).
pub fn oblivious(seen: &[bool], from: usize, d: usize) -> f64 {
    let free = free_windows(seen, d);
    let starts = free.get(from..).unwrap_or(&[]);
    if starts.is_empty() {
        return 0.0;
    }
    starts.iter().filter(|&&f| f).count() as f64 / starts.len() as f64
}

/// The informed intruder's success at one point: it starts at the first step in `from..`
/// whose dwell its prediction `predicted` says is unseen, and wins if the truth `seen` agrees;
/// with no such start predicted it picks at random (the oblivious rate).
pub fn informed(seen: &[bool], predicted: &[bool], from: usize, d: usize) -> f64 {
    let truth = free_windows(seen, d);
    let guess = free_windows(predicted, d);
    let first = (from..truth.len().min(guess.len())).find(|&i| guess[i]);
    match first {
        Some(i) => f64::from(u8::from(truth[i])),
        None => oblivious(seen, from, d),
    }
}

/// Fewest samples an analogue is judged on (see [`analogue_prediction`]).
pub(crate) const MIN_OVERLAP: usize = 10;

/// Lorenz's method of analogues on the observed tracks: the lag `L` (at least `window` steps)
/// whose past best matches the last `window` steps seen — every vehicle's position compared,
/// the mean distance over the samples both have (at least [`MIN_OVERLAP`]: a lag of nearly
/// the whole observation compares its first samples with the last, so one observed cycle is
/// enough to find a repeating one) — and the future is what followed that past, repeated
/// with period `L`. Returns the predicted tracks over every step (the observed as they were).
pub fn analogue_prediction(fleet: &Tracks, observed: usize, window: usize) -> Tracks {
    let end = observed.saturating_sub(1);
    let window = window.clamp(1, end.max(1));
    let mut best = (f64::INFINITY, end.max(1));
    for lag in window..=end {
        let k = window.min(end + 1 - lag);
        if k < MIN_OVERLAP.min(window) {
            break;
        }
        let mut cost = 0.0;
        for v in fleet {
            for w in 0..k {
                cost += (v[end - w] - v[end - w - lag]).norm();
            }
        }
        let cost = cost / k as f64;
        if cost < best.0 {
            best = (cost, lag);
        }
    }
    let lag = best.1;
    fleet
        .iter()
        .map(|v| {
            (0..v.len())
                .map(|i| {
                    if i <= end {
                        v[i]
                    } else {
                        v[end + 1 - lag + (i - end - 1) % lag]
                    }
                })
                .collect()
        })
        .collect()
}

/// The scores of one patrol against one prediction, averaged over the points.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Score {
    /// Success picking at random.
    pub oblivious: f64,
    /// Success with the prediction.
    pub informed: f64,
}

impl Score {
    /// What the prediction is worth.
    pub fn advantage(&self) -> f64 {
        self.informed - self.oblivious
    }
}

/// Scores the patrol `truth` against the prediction `predicted` over `points`.
pub fn score(truth: &Tracks, predicted: &Tracks, points: &[Vector3<f64>], g: &Game) -> Score {
    score_by(truth, points, g, |x, _, _, _| {
        seen_by(x, predicted, g.range_m)
    })
}

/// Scores the patrol `truth` over `points`, the predicted record at each point `x` being
/// `predict(x, seen, from, d)` (its true record, the watch's length and the dwell, in steps).
pub(crate) fn score_by(
    truth: &Tracks,
    points: &[Vector3<f64>],
    g: &Game,
    predict: impl Fn(&Vector3<f64>, &[bool], usize, usize) -> Vec<bool>,
) -> Score {
    let from = (g.observe_s / g.dt).round() as usize;
    let d = (g.dwell_s / g.dt).round().max(1.0) as usize;
    let (mut a, mut b) = (0.0, 0.0);
    for x in points {
        let seen = seen_by(x, truth, g.range_m);
        let pred = predict(x, &seen, from, d);
        a += oblivious(&seen, from, d);
        b += informed(&seen, &pred, from, d);
    }
    let n = points.len().max(1) as f64;
    Score {
        oblivious: a / n,
        informed: b / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(at: Vector3<f64>, n: usize) -> Tracks {
        vec![vec![at; n]]
    }

    /// A vehicle that never leaves the intruder's point: nobody ever wins.
    #[test]
    fn an_intruder_next_to_a_vehicle_that_never_leaves_cannot_win() {
        let x = Vector3::new(1.0, 0.0, 0.0);
        let fleet = still(x, 200);
        let g = Game {
            dwell_s: 5.0,
            range_m: 2.0,
            observe_s: 20.0,
            dt: 0.5,
        };
        let s = score(&fleet, &fleet, &[x], &g);
        assert_eq!((s.oblivious, s.informed), (0.0, 0.0));
    }

    /// A vehicle that passes the point every 10 s, seen for 2 s of each pass: with a dwell of
    /// 4 s the free starts are exactly known, so the oblivious rate is their share and an
    /// intruder who knows the schedule always wins.
    #[test]
    fn a_fixed_schedule_scores_as_computed_by_hand() {
        let dt = 0.5;
        let n = 400; // 200 s
        let x = Vector3::zeros();
        // Within range for the first 2 s (4 steps) of every 10 s (20 steps).
        let track: Vec<Vector3<f64>> = (0..n)
            .map(|i| {
                if i % 20 < 4 {
                    x
                } else {
                    Vector3::new(100.0, 0.0, 0.0)
                }
            })
            .collect();
        let fleet = vec![track];
        let g = Game {
            dwell_s: 4.0,
            range_m: 1.0,
            observe_s: 50.0,
            dt,
        };
        let s = score(&fleet, &fleet, &[x], &g);
        // A start i is free when steps i..=i+8 are all unseen: i mod 20 in 4..=11, 8 of 20.
        let from = 100;
        let d = 8;
        let starts = n - d - from;
        let free = (from..from + starts)
            .filter(|i| (4..=11).contains(&(i % 20)))
            .count();
        assert!(
            (s.oblivious - free as f64 / starts as f64).abs() < 1e-12,
            "{s:?}"
        );
        assert_eq!(s.informed, 1.0);
        // The analogue observer, matching the last 20 s seen, finds the period (a multiple of
        // it) in 50 s of watching: as good. (Matching only 4 s, all of them out of range, it
        // takes a lag of 4 s, which is no period, and loses.)
        let pred = analogue_prediction(&fleet, from, 40);
        assert_eq!(score(&fleet, &pred, &[x], &g).informed, 1.0);
        let short = analogue_prediction(&fleet, from, 8);
        assert_eq!(score(&fleet, &short, &[x], &g).informed, 0.0);
    }

    /// A prediction that is wrong everywhere it matters sends the intruder in when it is seen.
    #[test]
    fn a_wrong_prediction_loses() {
        let dt = 1.0;
        let x = Vector3::zeros();
        let far = Vector3::new(50.0, 0.0, 0.0);
        // Truth: seen from step 20 on. Prediction: never seen.
        let truth = vec![(0..60).map(|i| if i >= 20 { x } else { far }).collect()];
        let wrong = still(far, 60);
        let g = Game {
            dwell_s: 5.0,
            range_m: 1.0,
            observe_s: 20.0,
            dt,
        };
        let s = score(&truth, &wrong, &[x], &g);
        assert_eq!((s.oblivious, s.informed), (0.0, 0.0));
        assert!(s.advantage().abs() < 1e-12);
    }

    #[test]
    fn intruder_points_lie_on_the_contour_and_repeat_with_the_seed() {
        let st: Vec<Station> = (0..3)
            .map(|k| Station {
                index: k,
                arc: k as f64 * 10.0,
                position: Vector3::new(k as f64 * 10.0, 0.0, 5.0),
                tangent: Vector3::x(),
                e1: Vector3::y(),
                e2: Vector3::z(),
                reach: 1.0,
            })
            .collect();
        let a = intruder_points(&st, false, 50, 7);
        assert_eq!(a, intruder_points(&st, false, 50, 7));
        assert_ne!(a, intruder_points(&st, false, 50, 8));
        assert!(a
            .iter()
            .all(|p| p.y == 0.0 && p.z == 5.0 && (0.0..=20.0).contains(&p.x)));
    }
}

// ---------------------------------------------------------------------------------------------
// The command.

/// One row of the table: a patrol and what each observer makes of it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    /// The patrol scored.
    pub variant: String,
    /// (i) the analogue observer: it saw the vehicles, not the mission file.
    pub analogue: Score,
    /// (i) by the periodicity of visits: it saw only its own point.
    pub visits: Score,
    /// (ii) holds the mission file (and the key): it predicts exactly.
    pub mission_file: Score,
    /// (iii) holds the mission file but not the key (keyed patrols only).
    pub without_key: Option<Score>,
    /// The seconds watched.
    pub observed_s: f64,
    /// The seconds after the first game's watch (the later games start within its first half).
    pub played_s: f64,
    /// Where the vehicles will be, foretold by observers without the mission file.
    pub predictability: Vec<predict::HorizonError>,
}

/// The plans the mission flies (`cycles` cycles of a mission of cycles, else its plan), and
/// its schedule.
fn flown_plans(
    m: crate::mission::Mission,
    cycles: usize,
) -> anyhow::Result<(Vec<Plan>, Option<Warp>)> {
    let searched = m.map.cycles.searched();
    let v = crate::preflight::validate_mission_cycles(m, searched.then_some(cycles))
        .map_err(|e| anyhow::anyhow!("the mission's plans: {e}"))?;
    Ok((v.plans, v.warp))
}

/// Share of a cycle watched beyond the first: what an analogue of the present is matched
/// against (with exactly one cycle watched, its repeat is one sample long).
const WATCH_EXTRA: f64 = 0.25;

/// The default watch: the fleet's first bounce cycle (until the last vehicle is back at its
/// first station) and a quarter more, within the first half of a plan shorter than that.
fn watched(plans: &[Plan], cycle_len: usize, t_end: f64) -> f64 {
    let first = plans
        .iter()
        .map(|p| p.waypoint_time(cycle_len))
        .try_fold(0.0_f64, |a, t| Some(a.max(t?)));
    match first {
        Some(c) if c * (1.0 + WATCH_EXTRA) < t_end => c * (1.0 + WATCH_EXTRA),
        _ => t_end / 2.0,
    }
}

/// How a compared patrol's offsets are made.
#[derive(Clone, Copy)]
enum Offsets {
    /// By a map: the mission's (`None`) or another.
    Map(Option<crate::chaos::MapKind>),
    /// None: on the stations.
    Fixed,
    /// Drawn uniformly from the box the mission's orbit spans, seeded.
    Random(u64),
}

/// The mission's contour, timing and fleet with other offsets, as one plan of `waypoints`
/// waypoints (no search, no checks: only predictability is compared).
fn variant_plans(
    m: &crate::mission::Mission,
    offsets: Offsets,
    waypoints: usize,
) -> Result<Vec<Plan>, crate::plan::PlanError> {
    let mut v = m.clone();
    v.map.cycles = crate::mission::Cycles::Single;
    v.map.waypoints = waypoints;
    v.map.key = None;
    match offsets {
        Offsets::Map(Some(k)) => v.map.kind = k,
        Offsets::Map(None) => {}
        Offsets::Fixed => v.map.scale = 1e-9,
        Offsets::Random(seed) => {
            let stations = v.stations()?;
            return (0..v.vehicles.len())
                .map(|i| {
                    let inp = crate::plan::PlanInputs::for_vehicle(&v, &stations, i);
                    let s = seed
                        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                        .wrapping_add(i as u64);
                    crate::plan::plan_vehicle_random(&inp, s)
                })
                .collect();
        }
    }
    crate::plan::plan_mission(&v)
}

/// The mean of scores.
fn mean(scores: &[Score]) -> Score {
    let n = scores.len().max(1) as f64;
    Score {
        oblivious: scores.iter().map(|s| s.oblivious).sum::<f64>() / n,
        informed: scores.iter().map(|s| s.informed).sum::<f64>() / n,
    }
}

/// What the observers who hold the mission file predict: `file` (by default the patrol scored
/// itself, exactly) and, for a keyed patrol, `without_key` (the keyless plans).
#[derive(Clone, Copy, Default)]
struct FilePredictions<'a> {
    file: Option<&'a Tracks>,
    without_key: Option<&'a Tracks>,
}

/// Scores one patrol for every observer, averaged over `origins` games: the intruder acts
/// after watching `g.observe_s`, and in the later games that much plus k/(2·origins) of the
/// rest of the plan (one game's luck is large: the tower's rows moved by up to 0.1 from one
/// set of points to another).
fn score_row(
    variant: String,
    truth: &Tracks,
    predictions: FilePredictions,
    points: &[Vector3<f64>],
    g: &Game,
    origins: usize,
) -> Row {
    let FilePredictions {
        file: by_file,
        without_key,
    } = predictions;
    let steps = truth.iter().map(Vec::len).min().unwrap_or(0);
    let span = (steps as f64 * g.dt - g.observe_s).max(0.0);
    let (mut an, mut file, mut nokey, mut pos) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut vis = Vec::new();
    for k in 0..origins.max(1) {
        let game = Game {
            observe_s: g.observe_s + span * k as f64 / (2 * origins.max(1)) as f64,
            ..*g
        };
        let observed = (game.observe_s / g.dt).round() as usize;
        let window = ((g.dwell_s / g.dt).round() as usize).max(observed / 4);
        let analogue = analogue_prediction(truth, observed, window);
        an.push(score(truth, &analogue, points, &game));
        vis.push(visits::score(truth, points, &game));
        pos.push(predict::errors(truth, &analogue, observed, g.dt));
        file.push(score(truth, by_file.unwrap_or(truth), points, &game));
        if let Some(bare) = without_key {
            nokey.push(score(truth, bare, points, &game));
        }
    }
    Row {
        variant,
        analogue: mean(&an),
        visits: mean(&vis),
        mission_file: mean(&file),
        without_key: without_key.map(|_| mean(&nokey)),
        observed_s: g.observe_s,
        played_s: span,
        predictability: predict::mean(&pos),
    }
}

/// The watch in real seconds: `observe` if given, else until the schedule first reaches plan
/// time `watch_plan`.
fn watch_time(warp: Option<&Warp>, observe: Option<f64>, watch_plan: f64) -> f64 {
    match (observe, warp) {
        (Some(o), _) => o,
        (None, Some(w)) => w.reach(watch_plan),
        (None, None) => watch_plan,
    }
}

/// The mission's plans on the other schedules: a bounce mission's read at a chaotic pace
/// (`timing.schedule = "chaotic"` at its defaults, the mission's key or seed), a chaotic
/// one's at the plans' own pace; and both at one steady pace, the chaotic one's mean (a
/// slower patrol leaves longer gaps whatever its schedule: this row tells that apart from
/// what the chaos does).
fn other_schedules(
    m: &crate::mission::Mission,
    flown: &[Plan],
    warp: Option<&Warp>,
    points: &[Vector3<f64>],
    g: &Game,
    origins: usize,
    (observe, watch_plan, t_end): (Option<f64>, f64, f64),
) -> anyhow::Result<Vec<Row>> {
    let chaotic = match warp {
        Some(w) => w.clone(),
        None => {
            let mut c = m.clone();
            c.timing.schedule = crate::mission::Schedule::Chaotic {
                min_pace: crate::mission::DEFAULT_SCHEDULE_MIN_PACE,
                max_pace: crate::mission::DEFAULT_SCHEDULE_MAX_PACE,
                period: crate::mission::DEFAULT_SCHEDULE_PERIOD,
            };
            crate::plan::schedule::warp_of(&c, flown, t_end)?
                .ok_or_else(|| anyhow::anyhow!("no chaotic schedule"))?
        }
    };
    let took = chaotic.reach(t_end);
    let mean = t_end / took.max(1e-9);
    let steady = Warp::steady(mean, 2.0 * took)
        .ok_or_else(|| anyhow::anyhow!("no steady schedule at pace {mean}"))?;
    let label = format!("steady, pace {mean:.2}");
    let runs = if warp.is_some() {
        [
            ("bounce schedule".to_string(), None),
            (label, Some(&steady)),
        ]
    } else {
        [
            ("chaotic schedule".to_string(), Some(&chaotic)),
            (label, Some(&steady)),
        ]
    };
    Ok(runs
        .into_iter()
        .map(|(label, w)| {
            let tracks = sample_fleet(flown, w, g.dt);
            let own = Game {
                observe_s: watch_time(w, observe, watch_plan),
                ..*g
            };
            score_row(
                label,
                &tracks,
                FilePredictions::default(),
                points,
                &own,
                origins,
            )
        })
        .collect())
}

/// `hyperpatrol analyze adversary MISSION`: the table of docs/adversary.md.
pub fn run(a: &super::AdversaryArgs, out: &mut dyn std::io::Write) -> anyhow::Result<()> {
    let r = analyse(a)?;
    if a.output.json {
        return super::write_json(out, &r.rows);
    }
    table::write_table(out, &r.game, (r.points, r.origins), &r.rows)?;
    table::write_predictability(out, &r.rows)?;
    for f in r.failed {
        writeln!(out, "not compared: {f}")?;
    }
    Ok(())
}

/// What `analyze adversary` found: the game played (its watch the mission's), the rows, and
/// the compared patrols that could not be planned.
#[derive(Debug)]
pub struct Analysis {
    pub game: Game,
    pub points: usize,
    pub origins: usize,
    pub rows: Vec<Row>,
    pub failed: Vec<String>,
}

/// Plays the game of `a` on its mission and every compared patrol.
pub fn analyse(a: &super::AdversaryArgs) -> anyhow::Result<Analysis> {
    use crate::error::InvalidInput;
    for (name, v, lo) in [
        ("--dwell", a.dwell, 0.0),
        ("--sensor-range", a.sensor_range, 0.0),
    ] {
        if !(v.is_finite() && v > lo) {
            return Err(InvalidInput(format!("{name} must be > 0, got {v}")).into());
        }
    }
    if !(a.dt.is_finite() && (0.01..=10.0).contains(&a.dt)) {
        return Err(InvalidInput(format!("--dt must be in [0.01, 10] s, got {}", a.dt)).into());
    }
    let (_, m) = crate::error::mission_file(crate::mission::key::read_keyed(
        &a.mission,
        a.plan_key.as_deref(),
    ))?;
    let m =
        m.map_err(|e| InvalidInput(format!("invalid mission {}:\n{e}", a.mission.display())))?;
    let cycles = a.cycles as usize;
    let keyed = m.map.key.is_some();
    let (flown, warp) = flown_plans(m.clone(), cycles)?;
    let t_end = flown
        .iter()
        .map(Plan::duration)
        .fold(f64::INFINITY, f64::min);
    let observe_s = match a.observe {
        Some(o) if o.is_finite() && o > 0.0 && o < t_end => o,
        Some(o) => {
            return Err(InvalidInput(format!(
                "--observe must be in (0, {t_end:.1}) s (the plan), got {o}"
            ))
            .into())
        }
        None => watched(&flown, m.cycle_len(), t_end),
    };
    // The default watch is that far along the plans: in real time, longer at a slower pace.
    let watch_plan = observe_s;
    let observe_s = watch_time(warp.as_ref(), a.observe, watch_plan);
    let g = Game {
        dwell_s: a.dwell,
        range_m: a.sensor_range,
        observe_s,
        dt: a.dt,
    };
    let stations = m.stations()?;
    let points = intruder_points(&stations, m.contour.is_closed(), a.points as usize, a.seed);
    let truth = sample_fleet(&flown, warp.as_ref(), g.dt);
    let mut rows = Vec::new();
    let bare = if keyed {
        let mut k = m.clone();
        k.map.key = None;
        k.map.rekey = crate::mission::Rekey::Start;
        let (plans, w) = flown_plans(k, cycles)?;
        Some(sample_fleet(&plans, w.as_ref(), g.dt))
    } else {
        None
    };
    let name = if keyed { "mission, keyed" } else { "mission" };
    let origins = a.origins as usize;
    let keyless = FilePredictions {
        file: None,
        without_key: bare.as_ref(),
    };
    rows.push(score_row(
        name.into(),
        &truth,
        keyless,
        &points,
        &g,
        origins,
    ));
    if let Some(dir) = &a.flight {
        rows.push(flight::flown_row(
            dir,
            &m,
            &truth,
            keyless,
            &points,
            (&g, origins),
        )?);
    }
    let watch = (a.observe, watch_plan, t_end);
    rows.extend(other_schedules(
        &m,
        &flown,
        warp.as_ref(),
        &points,
        &g,
        origins,
        watch,
    )?);
    let waypoints = flown[0].waypoint_count();
    let ndmh = matches!(m.map.kind, crate::chaos::MapKind::Ndmh(_));
    let map = |name: &str| Offsets::Map(crate::chaos::MapKind::from_name(name).ok());
    let variants = [
        ("fixed orbit (S = 0)", Offsets::Fixed),
        (
            if ndmh {
                "NDMH, one plan"
            } else {
                "its map, one plan"
            },
            Offsets::Map(None),
        ),
        ("Henon", map("henon")),
        ("Lozi", map("lozi")),
        ("uniform random", Offsets::Random(a.seed)),
    ];
    let mut failed = Vec::new();
    for (label, offsets) in variants {
        match variant_plans(&m, offsets, waypoints) {
            Ok(p) => {
                let t = p.iter().map(Plan::duration).fold(f64::INFINITY, f64::min);
                let tracks = sample_plans(&p, g.dt, t);
                // Watched for its own first cycle, unless told otherwise: its pace is its own.
                let own = Game {
                    observe_s: match a.observe {
                        Some(o) => o.min(t),
                        None => watched(&p, m.cycle_len(), t),
                    },
                    ..g
                };
                let none = FilePredictions::default();
                rows.push(score_row(
                    label.into(),
                    &tracks,
                    none,
                    &points,
                    &own,
                    origins,
                ));
            }
            Err(e) => failed.push(format!("{label}: {e}")),
        }
    }
    Ok(Analysis {
        game: g,
        points: points.len(),
        origins,
        rows,
        failed,
    })
}
