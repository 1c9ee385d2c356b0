//! Setpoint pacing of the fleet's wake-ups on sped-up vehicle clocks.

use super::*;

/// A fleet of PX4 vehicles whose clocks run `speedup` times faster than the wall, flown by a
/// driver that wakes like the run loop does (at [`Fleet::next_wakeup`], but late by a random
/// 0–3 ms, as a loaded host's timer would), for the pacing tests.
struct Paced {
    fleet: Fleet,
    vehicles: Vec<Vehicle>,
    speedup: u64,
    wall: Duration,
    next_telemetry: Duration,
    rng: rand_chacha::ChaCha8Rng,
    /// Every setpoint sent: (target sysid, time_boot_ms), in order.
    setpoints: Vec<(u8, u32)>,
    /// Wake-ups (tick_due calls), and how many of them sent a setpoint.
    wakeups: u64,
    wakeups_sending: u64,
    /// Per vehicle, the stamp of the first setpoint after it joined (entered Transit): the
    /// origin of its setpoint schedule from then on.
    joined: BTreeMap<u8, Option<u32>>,
}

impl Paced {
    fn new(ids: &[u8], speedup: u64) -> Self {
        use rand::SeedableRng as _;
        let wall = Duration::from_secs(1);
        Self {
            fleet: fleet(ids, None),
            vehicles: ids.iter().map(|i| Vehicle::new(*i)).collect(),
            speedup,
            wall,
            next_telemetry: wall,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(17),
            setpoints: Vec::new(),
            wakeups: 0,
            wakeups_sending: 0,
            joined: BTreeMap::new(),
        }
    }

    /// Heartbeat and position of every vehicle, stamped with its true clock.
    fn telemetry(&mut self) {
        let boot = 10_000 + (self.wall.as_micros() as u64 * self.speedup) / 1_000;
        for v in &mut self.vehicles {
            v.boot_ms = u32::try_from(boot).unwrap_or(u32::MAX) - 50; // feed adds 50
            v.feed(&mut self.fleet, self.wall);
        }
    }

    /// Runs the loop until `until` (wall), answering mode changes like a perfect autopilot.
    fn run(&mut self, until: Duration) {
        use rand::Rng as _;
        while self.wall < until {
            let wake = self.fleet.next_wakeup(self.wall).min(self.next_telemetry);
            let late = Duration::from_micros(self.rng.gen_range(0..3_000));
            self.wall = self.wall.max(wake + late);
            if self.wall >= self.next_telemetry {
                self.telemetry();
                self.next_telemetry += Duration::from_millis(50);
            }
            self.fleet.tick_due(self.wall);
            self.wakeups += 1;
            let mut sent = false;
            let outs: Vec<FleetOutput> = self.fleet.drain_outputs().collect();
            for o in outs {
                let m = match o {
                    FleetOutput::Send(m) => m,
                    FleetOutput::Event(
                        id,
                        VehicleEvent::Transition {
                            to: State::Transit, ..
                        },
                    ) => {
                        self.joined.insert(id.0, None);
                        continue;
                    }
                    _ => continue,
                };
                match m {
                    MavMessage::COMMAND_LONG(c)
                        if c.command == mav::MavCmd::MAV_CMD_DO_SET_MODE =>
                    {
                        let mode = px4_custom_mode(c.param2 as u8, c.param3 as u8);
                        for v in &mut self.vehicles {
                            if v.id == c.target_system {
                                v.mode = mode;
                            }
                        }
                    }
                    MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                        self.setpoints.push((sp.target_system, sp.time_boot_ms));
                        if let Some(o @ None) = self.joined.get_mut(&sp.target_system) {
                            *o = Some(sp.time_boot_ms);
                        }
                        for v in &mut self.vehicles {
                            if v.id == sp.target_system {
                                v.ned = (sp.x, sp.y, sp.z);
                            }
                        }
                        sent = true;
                    }
                    _ => {}
                }
            }
            self.wakeups_sending += u64::from(sent);
        }
    }

    fn start_all(&mut self) {
        let start = command(
            mav::MavCmd::MAV_CMD_MISSION_START,
            0.0,
            0.0,
            DAEMON_COMPONENT.0,
        );
        self.fleet.handle_message(self.wall, &start);
        let got = sends(&mut self.fleet);
        assert_eq!(
            acks(&got),
            vec![(
                mav::MavCmd::MAV_CMD_MISSION_START,
                mav::MavResult::MAV_RESULT_ACCEPTED
            )]
        );
    }

    /// One vehicle's setpoint stamps (vehicle ms).
    fn stamps(&self, id: u8) -> Vec<u32> {
        self.setpoints
            .iter()
            .filter(|(t, _)| *t == id)
            .map(|(_, b)| *b)
            .collect()
    }
}

#[test]
fn jittery_wake_ups_stream_exactly_rate_hz_of_vehicle_time_none_early() {
    // 20 Hz at 5x: a setpoint every 50 ms of vehicle time, 10 ms of wall; the driver wakes
    // up to 3 ms (15 vehicle ms) late at random.
    let ids = [1u8, 2, 3, 4];
    let mut p = Paced::new(&ids, 5);
    p.run(Duration::from_millis(1_500));
    p.start_all();
    p.run(Duration::from_secs(8));
    for id in ids {
        assert_eq!(
            p.fleet.vehicle(SystemId(id)).map(VehicleMachine::state),
            Some(State::Patrol),
            "vehicle {id}"
        );
        // The schedule starts at the join's first setpoint: setpoint k after it is due at
        // origin + k·50 ms. None goes out before that (1 ms: stamps are truncated), none
        // later than the driver's lateness (3 ms wall, 15 ms vehicle) and the stamps'
        // truncation allow: no drift, no slot lost, exactly 20 Hz of vehicle time.
        let origin = p.joined.get(&id).copied().flatten();
        let Some(origin) = origin else {
            panic!("vehicle {id} never joined: {:?}", p.joined);
        };
        let after: Vec<u32> = p.stamps(id).into_iter().filter(|&b| b >= origin).collect();
        assert!(after.len() > 500, "vehicle {id}: {} setpoints", after.len());
        for (k, b) in after.iter().enumerate() {
            let nominal = origin + 50 * k as u32;
            assert!(
                *b + 1 >= nominal,
                "vehicle {id}: setpoint {k} early: {b} < {nominal}"
            );
            assert!(
                *b <= nominal + 17,
                "vehicle {id}: setpoint {k} late: {b} vs {nominal}"
            );
        }
        let in_window = after.iter().filter(|&&b| b < origin + 20_000).count();
        assert_eq!(
            in_window, 400,
            "vehicle {id}: setpoints in 20 s of vehicle time"
        );
    }
}

#[test]
fn one_wake_up_serves_every_due_vehicle_and_skips_missed_slots() {
    let ids = [1u8, 2, 3, 4, 5, 6];
    let mut p = Paced::new(&ids, 1);
    p.run(Duration::from_millis(1_500));
    p.start_all();
    p.run(Duration::from_secs(4));
    // Started together, the vehicles share their phase: each wake-up that sends at all sends
    // to every vehicle (far fewer wake-ups than setpoints).
    let streaming = p.setpoints.len() as u64;
    assert!(streaming > 6 * 40, "{streaming} setpoints");
    assert!(
        p.wakeups_sending * 5 < streaming,
        "{} wake-ups sent {streaming} setpoints",
        p.wakeups_sending
    );
    // A wake-up 175 ms late (3.5 periods at 20 Hz) sends one setpoint per vehicle, not a
    // burst of the missed ones, and the schedule stays on its grid.
    let before: Vec<u32> = ids
        .iter()
        .filter_map(|&id| p.stamps(id).last().copied())
        .collect();
    let n = p.setpoints.len();
    p.wall = p.fleet.next_wakeup(p.wall) + Duration::from_millis(175);
    p.fleet.tick_due(p.wall);
    let late: Vec<(u8, u32)> = sends(&mut p.fleet)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                Some((sp.target_system, sp.time_boot_ms))
            }
            _ => None,
        })
        .collect();
    let mut targets: Vec<u8> = late.iter().map(|(t, _)| *t).collect();
    targets.sort_unstable();
    assert_eq!(targets, ids.to_vec(), "one setpoint each after the stall");
    assert_eq!(p.setpoints.len(), n);
    p.setpoints.extend(late);
    p.run(p.wall + Duration::from_millis(500));
    for (id, last) in ids.iter().zip(before) {
        let after: Vec<u32> = p.stamps(*id).into_iter().filter(|&b| b > last).collect();
        // The stalled one (due at last + 50, sent 175 ms late), then on the old grid from
        // last + 250 ms on (`last` itself was up to 3 ms late on its slot).
        assert!(after.len() >= 8, "vehicle {id}: {after:?}");
        for (k, b) in after.iter().enumerate().skip(1) {
            let nominal = last + 50 * (k as u32 + 4);
            assert!(
                *b + 4 >= nominal && *b <= nominal + 4,
                "vehicle {id}: setpoint {k} after the stall at {b}, grid {nominal}"
            );
        }
    }
}

/// A vehicle whose telemetry arrives every few milliseconds is still ticked: its timers (here
/// the link-loss check once heartbeats stop while positions go on) run at their own pace.
#[test]
fn frequent_telemetry_does_not_starve_a_vehicles_timers() {
    let mut f = fleet(&[1], None);
    let mut v = Vehicle::new(1);
    let mut wall = Duration::from_secs(1);
    for _ in 0..40 {
        wall += Duration::from_millis(50);
        v.feed(&mut f, wall);
        f.tick_due(wall);
    }
    assert_eq!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::Ready)
    );
    // From now on positions every 5 ms, no heartbeat: the link times out after 3 s.
    for _ in 0..1000 {
        wall += Duration::from_millis(5);
        v.boot_ms += 5;
        let pos = MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            time_boot_ms: v.boot_ms,
            x: v.ned.0,
            y: v.ned.1,
            z: v.ned.2,
            ..Default::default()
        });
        f.handle_message(
            wall,
            &Incoming {
                sysid: SystemId(1),
                compid: ComponentId(1),
                msg: pos,
            },
        );
        if f.next_wakeup(wall) <= wall {
            f.tick_due(wall);
        }
    }
    assert_eq!(
        f.vehicle(SystemId(1)).map(|v| v.state()),
        Some(State::LinkLost)
    );
}
