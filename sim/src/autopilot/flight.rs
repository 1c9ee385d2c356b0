//! Stepping the stack: boot progress, failsafes, the setpoint of each behaviour (land, RTL),
//! touchdown, auto-disarm and the battery.

use nalgebra::Vector3;

use super::*;

impl Autopilot {
    // ----- stepping ----------------------------------------------------------------------------

    /// Advance the flight stack and physics by `dt` simulated seconds.
    pub fn step(&mut self, now_us: u64, dt: f64) {
        self.now_us = now_us;
        self.advance_boot(now_us);
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        self.failsafes();

        let motors = if self.armed {
            let sp = self.behavior_setpoint(dt);
            if self.flying {
                self.flew_since_arm = true;
                self.current_sp = Some(sp);
                // PX4: mc_pos_control flies on EKF2's vehicle_local_position, not the truth.
                self.ctrl.update(&sp, &self.quad.estimate(), dt)
            } else {
                self.current_sp = None;
                [IDLE_THROTTLE; 4]
            }
        } else {
            self.current_sp = None;
            [0.0; 4]
        };
        self.quad.step(motors, dt);
        self.after_step(dt);
    }

    /// Move the boot sequence on to the stage of `now_us`, announcing each stage entered.
    pub(super) fn advance_boot(&mut self, now_us: u64) {
        let target = self.boot.stage_at(now_us);
        while self.stage < target {
            self.stage = match self.stage {
                BootStage::Initialising => BootStage::Attitude,
                BootStage::Attitude => BootStage::GpsFix,
                BootStage::GpsFix => BootStage::Origin,
                BootStage::Origin | BootStage::Ready => BootStage::Ready,
            };
            for t in boot::stage_texts(self.flavor, self.stage) {
                self.text(Severity::Info, *t);
            }
            if self.stage == BootStage::Origin {
                // Home is set where the EKF origin is (flat terrain, vehicle on the ground).
                self.events.push(Event::OriginSet);
                self.events.push(Event::HomeChanged);
            }
        }
    }

    pub(super) fn start_flying(&mut self) {
        if self.armed && !self.flying {
            self.flying = true;
            self.touchdown_s = 0.0;
            self.idle_since_us = None;
            self.ctrl.reset();
        }
    }

    pub(super) fn failsafes(&mut self) {
        let now = self.now_us;
        // PX4: offboard signal lost (offboardCheck.cpp: no setpoint for COM_OF_LOSS_T), action from
        // failsafe/failsafe.cpp fromOffboardLossActParam; v1.15 names it COM_OBL_RC_ACT (0 Position,
        // ... 5 Hold), the sim keeps the older COM_OBL_ACT 0 Land/1 Hold/2 Return (differs, §7).
        if self.flavor == Flavor::Px4
            && self.strict_offboard
            && self.mode.behavior == Behavior::Guided
        {
            let last = self.offboard.map(|t| t.received_us).unwrap_or(0);
            let timeout_us = (self.tuning.offboard_loss_s.max(0.0) * 1e6) as u64;
            if now.saturating_sub(last) > timeout_us {
                let (b, what) = match self.tuning.offboard_loss_action {
                    0 => (Behavior::Land, "landing"),
                    2 => (Behavior::Rtl, "returning"),
                    _ => (Behavior::Hold, "holding"),
                };
                self.text(
                    Severity::Critical,
                    format!("Failsafe: offboard signal lost, {what}"),
                );
                self.enter_behavior(b);
            }
        }
        // ArduPilot: velocity/acceleration targets time out, position targets persist.
        if self.flavor == Flavor::ArduPilot && self.mode.behavior == Behavior::Guided {
            let timeout_us = (self.tuning.guided_timeout_s.max(0.0) * 1e6) as u64;
            if let Some(t) = self.guided {
                if t.expires && now.saturating_sub(t.received_us) > timeout_us {
                    let here = self.pos();
                    self.guided = Some(GuidedTarget {
                        sp: Setpoint {
                            pos: Some(t.sp.pos.unwrap_or(here)),
                            vel: None,
                            acc: None,
                            yaw: Some(self.yaw_hold),
                            yaw_rate: None,
                        },
                        received_us: t.received_us,
                        expires: false,
                    });
                }
            }
        }
    }

    /// The setpoint of the current behaviour (and whether motors should fly: `self.flying`).
    pub(super) fn behavior_setpoint(&mut self, dt: f64) -> Setpoint {
        match self.mode.behavior {
            Behavior::Manual | Behavior::Hold => self.hold_setpoint(),
            Behavior::Guided => {
                let target = self
                    .guided
                    .map(|t| t.sp)
                    .unwrap_or_else(|| self.hold_setpoint());
                // PX4: mc_pos_control Takeoff/Takeoff.cpp, updateTakeoffState: leaves the ground
                // when the setpoint asks to climb.
                if !self.flying && self.flavor == Flavor::Px4 && wants_climb(&target, &self.pos()) {
                    self.start_flying();
                }
                target
            }
            Behavior::Takeoff => {
                let Some(target) = self.takeoff else {
                    return self.hold_setpoint();
                };
                self.start_flying();
                Setpoint {
                    pos: Some(target),
                    vel: None,
                    acc: None,
                    yaw: Some(self.yaw_hold),
                    yaw_rate: None,
                }
            }
            Behavior::Mission => self.mission_setpoint(dt),
            Behavior::Rtl => {
                let mut st = self.rtl.unwrap_or_else(|| self.rtl_begin());
                if !self.flying && !matches!(st.phase, RtlPhase::Land(_)) {
                    if self.on_ground() {
                        // On the ground already: nothing to return from.
                        st.phase = RtlPhase::Land(self.land_here());
                    } else {
                        self.start_flying();
                    }
                }
                let sp = self.rtl_step(&mut st, dt);
                self.rtl = Some(st);
                sp
            }
            Behavior::Land => {
                let mut st = self.land.unwrap_or_else(|| self.land_here());
                let sp = self.land_step(&mut st, dt);
                self.land = Some(st);
                sp
            }
        }
    }

    pub(super) fn land_here(&self) -> LandState {
        let p = self.pos();
        LandState {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    }

    /// PX4: flight_mode_manager FlightTaskAuto.cpp, _prepareLandSetpoints: MPC_LAND_SPEED near the
    /// ground, interpolated up to MPC_Z_VEL_MAX_DN between MPC_LAND_ALT2 and MPC_LAND_ALT1; the
    /// sim steps at MPC_LAND_ALT2 (differs, §7; not re-read today).
    pub(super) fn land_step(&self, st: &mut LandState, dt: f64) -> Setpoint {
        let p = self.pos();
        let alt = -p.z;
        let speed = if alt > self.tuning.land_alt_low {
            self.tuning.speed_dn
        } else {
            self.tuning.land_speed
        }
        .max(0.1);
        st.z = (st.z + speed * dt).min(p.z + 2.0).min(1.0);
        Setpoint {
            pos: Some(Vector3::new(st.x, st.y, st.z)),
            vel: Some(Vector3::new(0.0, 0.0, speed)),
            acc: None,
            yaw: Some(self.yaw_hold),
            yaw_rate: None,
        }
    }

    /// PX4: navigator rtl_direct.cpp: climb to RTL_RETURN_ALT (lowered near home by
    /// RTL_CONE_ANG), return, descend to RTL_DESCEND_ALT, land; the sim has no cone and no
    /// descend stop (differs, §7).
    pub(super) fn rtl_begin(&self) -> RtlState {
        let p = self.pos();
        let z = (self.home_ned.z - self.tuning.rtl_alt).min(p.z);
        RtlState {
            phase: RtlPhase::Climb,
            z,
        }
    }

    pub(super) fn rtl_step(&self, st: &mut RtlState, dt: f64) -> Setpoint {
        let p = self.pos();
        let home = self.home_ned;
        if st.phase == RtlPhase::Climb && p.z <= st.z + 0.5 {
            st.phase = RtlPhase::Return;
        }
        if st.phase == RtlPhase::Return {
            let d = Vector3::new(home.x - p.x, home.y - p.y, 0.0).norm();
            if d < 1.0 && self.quad.state.vel.xy().norm() < 0.5 {
                st.phase = RtlPhase::Land(LandState {
                    x: home.x,
                    y: home.y,
                    z: p.z,
                });
            }
        }
        match &mut st.phase {
            RtlPhase::Climb => Setpoint {
                pos: Some(Vector3::new(self.hold_pos.x, self.hold_pos.y, st.z)),
                vel: None,
                acc: None,
                yaw: Some(self.yaw_hold),
                yaw_rate: None,
            },
            RtlPhase::Return => Setpoint {
                pos: Some(Vector3::new(home.x, home.y, st.z)),
                vel: None,
                acc: None,
                yaw: Some(self.yaw_hold),
                yaw_rate: None,
            },
            RtlPhase::Land(l) => self.land_step(l, dt),
        }
    }

    /// Whether the active behaviour is bringing the vehicle down to the ground, and whether
    /// touching down ends the flight (disarm).
    pub(super) fn descending(&self) -> (bool, bool) {
        match self.mode.behavior {
            Behavior::Land => (true, true),
            Behavior::Rtl => {
                let landing = matches!(
                    self.rtl,
                    Some(RtlState {
                        phase: RtlPhase::Land(_),
                        ..
                    })
                );
                (landing, landing)
            }
            Behavior::Mission if self.run.in_landing() => (true, true),
            _ => {
                let low = self
                    .current_sp
                    .and_then(|sp| sp.pos)
                    .map(|p| p.z > self.home_ned.z - 0.3)
                    .unwrap_or(false);
                let sinking = self
                    .current_sp
                    .map(|sp| sp.pos.is_none() && sp.vel.is_some_and(|v| v.z > 0.05))
                    .unwrap_or(false);
                (self.takeoff.is_none() && (low || sinking), false)
            }
        }
    }

    pub(super) fn after_step(&mut self, dt: f64) {
        let on_ground = self.on_ground();
        let p = self.pos();
        if !self.armed && on_ground {
            self.wander_altitude();
        }

        // Takeoff completion. PX4 (navigator mission_block.cpp, is_mission_item_reached):
        // reached within NAV_MC_ALT_RAD below the target; the commander then switches to
        // AUTO.LOITER. Its loiter point is the take-off's position setpoint, not where the
        // switch happened (takeoff.cpp on_active: setLoiterItemFromCurrentPositionSetpoint;
        // loiter.cpp set_loiter_position keeps a loiter it is already on): the vehicle climbs
        // on to the target and holds there, 4.8-5.2 m of a 5 m take-off on real SITL.
        if let Some(t) = self.takeoff {
            if self.flying && p.z <= t.z + self.tuning.takeoff_alt_rad {
                self.takeoff = None;
                if self.flavor == Flavor::Px4 && self.mode.behavior == Behavior::Takeoff {
                    let yaw = self.yaw_hold;
                    self.enter_behavior(Behavior::Hold);
                    self.hold_pos = t;
                    self.yaw_hold = yaw;
                }
            }
        }

        // Touchdown.
        if self.flying {
            let (descending, ends_flight) = self.descending();
            if on_ground && descending {
                self.touchdown_s += dt;
                if self.touchdown_s >= TOUCHDOWN_S {
                    self.flying = false;
                    self.touchdown_s = 0.0;
                    self.capture_hold();
                    if ends_flight {
                        if self.mode.behavior == Behavior::Mission {
                            self.mission_landed();
                        }
                        self.land = None;
                        self.rtl = None;
                        self.disarm_now("Landed: disarming");
                    } else {
                        self.idle_since_us = Some(self.now_us);
                    }
                }
            } else {
                self.touchdown_s = 0.0;
            }
        } else if self.armed && on_ground && self.descending().1 {
            // LAND/RTL while idling on the ground: nothing to descend, the landing is complete.
            if self.mode.behavior == Behavior::Mission {
                self.mission_landed();
            }
            self.rtl = None;
            self.land = None;
            self.disarm_now("Landed: disarming");
        }

        // Auto-disarm when armed on the ground and not taking off. PX4: commander
        // Commander.cpp auto-disarm: COM_DISARM_PRFLT before take-off, COM_DISARM_LAND after.
        if self.armed && !self.flying {
            let since = *self.idle_since_us.get_or_insert(self.now_us);
            let delay = if self.flew_since_arm {
                self.tuning.disarm_delay_land_s
            } else {
                self.tuning.disarm_delay_preflight_s
            };
            if delay > 0.0 && self.now_us.saturating_sub(since) as f64 >= delay * 1e6 {
                self.disarm_now("Disarming: auto disarm");
            }
        }

        // Battery.
        let avg = self.quad.state.motors.iter().sum::<f64>() / 4.0;
        self.battery.current_a = match (self.armed, self.flying) {
            (false, _) => 0.3,
            (true, false) => 1.5,
            (true, true) => 5.0 + 40.0 * avg,
        };
        self.battery.used_mah += self.battery.current_a * dt / 3.6;
    }
}

/// How far PX4's altitude estimate may drift from home before the commander sets home
/// again while disarmed: 2·epv, epv ≈ 0.28 m on SIH (measured: home steps of 0.07-0.56 m
/// every 15-30 s). PX4: commander HomePosition.cpp, update: re-set when disarmed and the
/// estimate is > 2·eph / 2·epv away (the sim models the vertical test only).
const HOME_RESET_DRIFT_M: f64 = 0.56;

impl Autopilot {
    /// While disarmed on the ground the altitude estimate wanders (PX4 v1.15.4 SIH, measured:
    /// over 1 m in a minute, ~0.07 m/s rms) and home stays put until the estimate is more than
    /// 2·epv from it, then jumps to it; arming freezes the estimate and sets home where the
    /// vehicle is (`arm`). The estimate is modelled as the frame's origin altitude: every
    /// AMSL figure (GLOBAL_POSITION_INT.alt, a NAV_TAKEOFF or GLOBAL_INT target in AMSL)
    /// moves with it, while home keeps its AMSL altitude, so relative_alt on the ground shows
    /// the drift since home was last set, and a take-off aimed from a home heard before
    /// arming misses by it. Two slow sines, phased per vehicle: bounded, smooth, repeatable.
    fn wander_altitude(&mut self) {
        if self.home_wander_m <= 0.0 {
            return;
        }
        let t = self.now_us as f64 * 1e-6;
        let alt = self.boot_alt_m + self.home_wander_m * wander(t, self.wander_phase);
        let moved = alt - self.frame.origin().alt_m;
        self.frame = self.frame.with_alt(alt);
        // Home keeps its altitude AMSL in the moved frame, until the drift resets it.
        self.home_ned.z += moved;
        if (self.home_ned.z - self.pos().z).abs() > HOME_RESET_DRIFT_M {
            self.home_ned.z = self.pos().z;
            self.events.push(Event::HomeChanged);
        }
    }
}

/// The estimate's drift at `t` s in units of its amplitude: two slow sines (40 and 13 s),
/// ~0.15 amplitudes/s rms, like SIH's baro-driven drift.
pub(super) fn wander(t: f64, phase: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    0.6 * (tau * t / 40.0 + phase).sin() + 0.4 * (tau * t / 13.0 + 1.7 * phase).sin()
}

/// A PX4 offboard target that asks to leave the ground.
fn wants_climb(sp: &Setpoint, here: &Vector3<f64>) -> bool {
    sp.pos.is_some_and(|p| p.z < here.z - 0.3)
        || (sp.pos.is_none() && sp.vel.is_some_and(|v| v.z < -0.1))
}
