//! Building one candidate leg: its orbit, its waypoints and its timing.

use super::*;

impl CyclePlanner {
    /// Candidate `c` of vehicle `v`'s leg of cycle `k` (`last`: the plan's final cycle, which
    /// ends at rest at its own last waypoint, without ghosts).
    pub(super) fn candidate(
        &self,
        v: usize,
        k: usize,
        c: usize,
        last: bool,
    ) -> Result<Candidate, CandidateError> {
        let l = self.cycle_len();
        let ghosts = if last || self.m.timing.mode == TimingMode::Paper {
            0
        } else {
            GHOSTS
        };
        let inp = PlanInputs::for_vehicle(&self.m, &self.stations, v);
        let map = &self.m.map.kind;
        let bound = self.m.map.bound;
        let delta = |x: State| -> State {
            let mut rng = match &self.m.map.key {
                Some(key) => ChaCha8Rng::from_seed(key.candidate_seed(
                    &self.m.name,
                    self.m.vehicles[v].id,
                    k,
                    c,
                )),
                None => ChaCha8Rng::seed_from_u64(candidate_seed(self.m.map.search_seed, k, v, c)),
            };
            [
                x[0] + rng.gen_range(-DELTA..DELTA),
                x[1] + rng.gen_range(-DELTA..DELTA),
            ]
        };
        // The state at the cycle's first iterate, and that iterate.
        let (start_state, n_start) = if k == 0 {
            let n0 = self.m.map.transient;
            let init = self.m.vehicles[v].initial;
            let state = if c == 0 {
                chaos::advance(map, init, 1, n0 - 1, bound)
            } else {
                let p = (PREROLL as u64).min(n0 - 1);
                chaos::advance(map, init, 1, n0 - 1 - p, bound)
                    .and_then(|y| chaos::advance(map, delta(y), n0 - p, p, bound))
            };
            let state = state.map_err(|e| {
                if c == 0 {
                    CandidateError::Plan(super::super::diverged(&inp, e))
                } else {
                    CandidateError::Orbit(e)
                }
            })?;
            (state, n0)
        } else {
            let p = self.patrol(v)?;
            let n_h = p.orbit_n + l as u64;
            let state = if c == 0 {
                p.orbit[l]
            } else {
                let pre = PREROLL.min(l);
                chaos::advance(
                    map,
                    delta(p.orbit[l - pre]),
                    n_h - pre as u64,
                    pre as u64,
                    bound,
                )
                .map_err(CandidateError::Orbit)?
            };
            (state, n_h)
        };
        let orbit = chaos::Orbit::new(map, start_state, n_start, bound)
            .map_err(CandidateError::Orbit)?
            .take(l + 1 + ghosts)
            .map(|r| r.map(|(_, s)| s))
            .collect::<Result<Vec<State>, _>>()
            .map_err(CandidateError::Orbit)?;
        let (j0, t0, start) = if k == 0 {
            (0, 0.0, None)
        } else {
            let prev = self.patrol(v)?.plan.legs.last().expect("a plan has a leg");
            let (t_h, hand) =
                prev.state_at(l)
                    .ok_or(CandidateError::Timing(TimingError::TooFewWaypoints {
                        got: prev.trajectory.waypoint_count(),
                    }))?;
            (prev.j0 + l, prev.t0 + t_h, Some(hand))
        };
        let mut positions = Vec::with_capacity(orbit.len() + 2);
        for (i, s) in orbit.iter().enumerate() {
            positions.push(match (i, start) {
                (0, Some(h)) => h.pos,
                _ => super::super::waypoint(&inp, j0 + i, s),
            });
        }
        let held_yaw = match self.m.stream.yaw {
            YawMode::AlongTrack => held_headings(&positions),
            _ => Vec::new(),
        };
        let trajectory = time_leg(&self.m, start, positions).map_err(CandidateError::Timing)?;
        let flown = trajectory.waypoint_count();
        Ok(Candidate {
            leg: Leg {
                t0,
                j0,
                flown,
                trajectory,
                held_yaw,
            },
            orbit,
            orbit_n: n_start,
        })
    }
}

/// The timing of a leg: from rest (`start` = `None`, the first cycle) or from the previous
/// leg's hand-over state; the paper's rest-to-rest segments need no hand-over state.
fn time_leg(
    m: &Mission,
    start: Option<Kinematics>,
    positions: Vec<Vector3<f64>>,
) -> Result<Trajectory, TimingError> {
    match (m.timing.mode, start) {
        (TimingMode::Paper, _) => Trajectory::paper_owned(positions, m.timing.segment_duration),
        (TimingMode::Smooth, None) => Trajectory::smooth_owned(positions, &m.timing.limits),
        (TimingMode::Smooth, Some(s)) => Trajectory::smooth_from(&s, positions, &m.timing.limits),
    }
}

impl CyclePlanner {
    /// Whether the next cycle can start from `cand`'s hand-over: its own orbit continued (the
    /// next cycle's candidate 0) must be timeable from the hand-over's velocity and
    /// acceleration. A moving start is not always reachable within the limits
    /// ([`TimingError::StartNotReachable`]), and every candidate of the next cycle starts from
    /// the same state, so a leg is only accepted with one way on.
    pub(super) fn continuable(&self, v: usize, cand: &Candidate) -> bool {
        if self.m.timing.mode == TimingMode::Paper {
            return true; // rest-to-rest: every waypoint is a stop
        }
        let l = self.cycle_len();
        let Some((_, hand)) = cand.leg.state_at(l) else {
            return false;
        };
        let inp = PlanInputs::for_vehicle(&self.m, &self.stations, v);
        let n_h = cand.orbit_n + l as u64;
        let Ok(orbit) = chaos::Orbit::new(&self.m.map.kind, cand.orbit[l], n_h, self.m.map.bound)
        else {
            return false;
        };
        let j_h = cand.leg.j0 + l;
        let mut positions = Vec::with_capacity(l + 1 + GHOSTS + 2);
        for (i, r) in orbit.take(l + 1 + GHOSTS).enumerate() {
            let Ok((_, s)) = r else { return false };
            positions.push(if i == 0 {
                hand.pos
            } else {
                super::super::waypoint(&inp, j_h + i, &s)
            });
        }
        time_leg(&self.m, Some(hand), positions).is_ok()
    }
}

impl CyclePlanner {
    /// Vehicle `v`'s patrol, which every vehicle has from cycle 1 on.
    fn patrol(&self, v: usize) -> Result<&Patrol, CandidateError> {
        self.patrols
            .get(v)
            .and_then(Option::as_ref)
            .ok_or(CandidateError::NoPreviousCycle)
    }
}
