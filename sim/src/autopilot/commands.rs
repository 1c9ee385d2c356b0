//! Arming and the commands (COMMAND_LONG/INT) of the stack: take-off, land, RTL, missions,
//! speed, reposition, home and parameters.

use nalgebra::Vector3;

use super::*;

impl Autopilot {
    // ----- arming ------------------------------------------------------------------------------

    pub fn arm(&mut self, force: bool) -> Result<(), Refusal> {
        if self.armed {
            return Ok(());
        }
        if !force && self.tuning.arming_checks {
            if let Some((result, texts)) = boot::arm_refusal(self.flavor, self.stage) {
                // Critical, as both stacks send them; out before the ACK (see commands.rs).
                for t in texts {
                    self.text(Severity::Critical, *t);
                }
                return Err(Refusal {
                    result,
                    reason: None,
                });
            }
        }
        // PX4: HealthAndArmingChecks/checks/modeCheck.cpp, checkArmingRequirement: AUTO.RTL and
        // AUTO.LAND carry mode_req_prevent_arming (ModeUtil/mode_requirements.cpp), OFFBOARD
        // needs a live offboard signal; the reason goes out as an event only, and
        // Commander::arm says "Resolve system health failures first" (TRANSITION_DENIED, which
        // Commander::handle_command ACKs TEMPORARILY_REJECTED).
        let px4_mode_refuses = self.flavor == Flavor::Px4
            && (matches!(self.mode.behavior, Behavior::Rtl | Behavior::Land)
                || (self.mode.behavior == Behavior::Guided
                    && self.strict_offboard
                    && !self.offboard_stream_alive()));
        if !force && px4_mode_refuses {
            return Err(Refusal::new(
                CmdResult::TemporarilyRejected,
                "Arming denied: Resolve system health failures first",
            ));
        }
        if !force
            && self.flavor == Flavor::ArduPilot
            && matches!(self.mode.behavior, Behavior::Rtl | Behavior::Land)
        {
            return Err(Refusal::new(CmdResult::Denied, "Arm: Mode not armable"));
        }
        self.armed = true;
        self.flying = false;
        self.flew_since_arm = false;
        self.idle_since_us = Some(self.now_us);
        self.ctrl.reset();
        self.capture_hold();
        // Like both real stacks: home is where the vehicle arms. PX4: commander HomePosition.cpp,
        // setOnArming (it sets home again when it detects the take-off; the sim does not, §4a).
        if self.on_ground() {
            // The terrain is flat at the origin altitude: home sits on it.
            let p = self.pos();
            self.home_ned = Vector3::new(p.x, p.y, 0.0);
            self.events.push(Event::HomeChanged);
        }
        // PX4: the navigator runs no mode while disarmed (navigator_main.cpp), so a take-off
        // chosen on the ground is aimed when arming activates it (takeoff.cpp on_activation).
        if self.flavor == Flavor::Px4 && self.mode.behavior == Behavior::Takeoff {
            self.takeoff = Some(self.px4_takeoff_point());
        }
        self.text(Severity::Info, "Arming motors");
        self.events.push(Event::StateChanged);
        Ok(())
    }

    pub fn disarm(&mut self, force: bool) -> Result<(), Refusal> {
        if !self.armed {
            return Ok(());
        }
        if !force && self.flying && !self.on_ground() {
            // PX4: Commander::disarm refuses with "Disarming denied: not landed"
            // (TRANSITION_DENIED → TEMPORARILY_REJECTED in Commander::handle_command).
            let (result, why) = match self.flavor {
                Flavor::ArduPilot => (CmdResult::Denied, "Disarm: vehicle is flying (use force)"),
                Flavor::Px4 => (
                    CmdResult::TemporarilyRejected,
                    "Disarming denied: not landed",
                ),
            };
            return Err(Refusal::new(result, why));
        }
        self.disarm_now("Disarming motors");
        Ok(())
    }

    pub(super) fn disarm_now(&mut self, why: &str) {
        self.armed = false;
        self.flying = false;
        self.takeoff = None;
        self.speed_override = None;
        self.idle_since_us = None;
        self.touchdown_s = 0.0;
        self.ctrl.reset();
        self.apply_limits();
        self.text(Severity::Info, why);
        self.events.push(Event::StateChanged);
    }

    // ----- commands ----------------------------------------------------------------------------

    /// MAV_CMD_NAV_TAKEOFF. `alt` is the command's param7: ArduPilot metres above home,
    /// PX4 metres AMSL (NaN = use MIS_TAKEOFF_ALT).
    pub fn takeoff(&mut self, alt: f64) -> Result<(), Refusal> {
        match self.flavor {
            Flavor::ArduPilot => {
                if !self.armed || self.mode.behavior != Behavior::Guided {
                    return Err(Refusal::new(
                        CmdResult::Failed,
                        "Takeoff: must be armed and in GUIDED",
                    ));
                }
                if self.flying && !self.on_ground() {
                    return Err(Refusal::new(CmdResult::Failed, "Takeoff: already flying"));
                }
                if !(alt.is_finite() && alt > 0.0) {
                    return Err(Refusal::new(CmdResult::Failed, "Takeoff: bad altitude"));
                }
                let target = self.takeoff_point(alt);
                self.takeoff = Some(target);
                self.yaw_hold = self.heading();
                self.guided = Some(GuidedTarget {
                    sp: Setpoint {
                        pos: Some(target),
                        vel: None,
                        acc: None,
                        yaw: Some(self.yaw_hold),
                        yaw_rate: None,
                    },
                    received_us: self.now_us,
                    expires: false,
                });
                self.start_flying();
                Ok(())
            }
            Flavor::Px4 => {
                // PX4: Commander.cpp, handle_command(VEHICLE_CMD_NAV_TAKEOFF): nothing but a
                // change of the user's mode to AUTO.TAKEOFF (accepted disarmed too; arming then
                // takes off); refused as any mode change is (TEMPORARILY_REJECTED).
                let mode = modes::for_behavior(self.flavor, Behavior::Takeoff);
                self.request_mode(mode)?;
                self.takeoff_request = Some(alt);
                if self.armed {
                    self.takeoff = Some(self.px4_takeoff_point());
                }
                Ok(())
            }
        }
    }

    /// MAV_CMD_NAV_LAND / LAND mode.
    pub fn land(&mut self) -> Result<(), Refusal> {
        self.request_mode(modes::for_behavior(self.flavor, Behavior::Land))
    }

    /// MAV_CMD_NAV_RETURN_TO_LAUNCH / RTL mode.
    pub fn rtl(&mut self) -> Result<(), Refusal> {
        self.request_mode(modes::for_behavior(self.flavor, Behavior::Rtl))
    }

    /// MAV_CMD_NAV_LOITER_UNLIM: hold where we are.
    pub fn loiter(&mut self) -> Result<(), Refusal> {
        self.request_mode(modes::for_behavior(self.flavor, Behavior::Hold))
    }

    /// MAV_CMD_MISSION_START from item `first`.
    pub fn mission_start(&mut self, first: Option<u16>) -> Result<(), Refusal> {
        if let Some(seq) = first {
            self.mission_set_current(seq);
        }
        let mode = modes::for_behavior(self.flavor, Behavior::Mission);
        if self.mode == mode {
            self.mission_enter();
            return Ok(());
        }
        self.request_mode(mode)
    }

    /// MAV_CMD_DO_CHANGE_SPEED: `speed` m/s for ground/air speed types (0, 1); climb and
    /// descent types are accepted and ignored. Negative = back to the parameter.
    pub fn change_speed(&mut self, speed_type: u32, speed: f64) -> Result<(), Refusal> {
        if speed_type > 3 || !speed.is_finite() {
            return Err(Refusal {
                result: CmdResult::Failed,
                reason: None,
            });
        }
        if speed_type <= 1 {
            self.speed_override = (speed > 0.0).then_some(speed.clamp(0.1, 30.0));
            self.apply_limits();
        }
        Ok(())
    }

    /// MAV_CMD_DO_REPOSITION: fly to a point (NaN fields keep the current value).
    /// `alt_amsl` metres AMSL; `yaw` rad; `change_mode` = bit 0 of param2.
    pub fn reposition(
        &mut self,
        lat_deg: f64,
        lon_deg: f64,
        alt_amsl: f64,
        yaw: f64,
        speed: f64,
        change_mode: bool,
    ) -> Result<(), Refusal> {
        if !self.has_position() {
            return Err(Refusal::new(CmdResult::Denied, "Reposition: no position"));
        }
        let here = self.frame.to_geo(&self.pos());
        let ok = |v: f64| v.is_finite() && v != 0.0;
        let target_geo = GeoPoint {
            lat_deg: if ok(lat_deg) { lat_deg } else { here.lat_deg },
            lon_deg: if ok(lon_deg) { lon_deg } else { here.lon_deg },
            alt_m: if alt_amsl.is_finite() {
                alt_amsl
            } else {
                here.alt_m
            },
        };
        let target = self.frame.to_ned(&target_geo);
        if speed.is_finite() && speed > 0.0 {
            self.speed_override = Some(speed.clamp(0.1, 30.0));
            self.apply_limits();
        }
        match self.flavor {
            Flavor::ArduPilot => {
                if self.mode.behavior != Behavior::Guided {
                    if !change_mode {
                        return Err(Refusal::new(CmdResult::Failed, "Reposition: not in GUIDED"));
                    }
                    self.request_mode(modes::for_behavior(self.flavor, Behavior::Guided))?;
                }
                if yaw.is_finite() {
                    self.yaw_hold = yaw;
                }
                self.takeoff = None;
                self.guided = Some(GuidedTarget {
                    sp: Setpoint {
                        pos: Some(target),
                        vel: None,
                        acc: None,
                        yaw: Some(self.yaw_hold),
                        yaw_rate: None,
                    },
                    received_us: self.now_us,
                    expires: false,
                });
            }
            Flavor::Px4 => {
                // PX4: Commander.cpp DO_REPOSITION: AUTO.LOITER only with param2 bit 0 (else
                // UNSUPPORTED); navigator_main.cpp moves the loiter point, armed only, NaN keeps.
                // The sim always switches and reads 0 as "keep" (differs, §7).
                let hold = modes::for_behavior(self.flavor, Behavior::Hold);
                if self.mode != hold {
                    self.request_mode(hold)?;
                }
                self.hold_pos = target;
                if yaw.is_finite() {
                    self.yaw_hold = yaw;
                }
                if self.armed && !self.flying && target.z < self.pos().z - 0.3 {
                    self.start_flying();
                }
            }
        }
        Ok(())
    }

    /// MAV_CMD_DO_SET_HOME: `None` = here.
    pub fn set_home(&mut self, at: Option<GeoPoint>) -> Result<(), Refusal> {
        if !self.has_position() {
            return Err(Refusal::new(CmdResult::Denied, "Set home: no position"));
        }
        self.home_ned = match at {
            Some(g) if g.lat_deg.is_finite() && g.lon_deg.is_finite() && g.alt_m.is_finite() => {
                self.frame.to_ned(&g)
            }
            Some(_) => {
                return Err(Refusal {
                    result: CmdResult::Failed,
                    reason: None,
                })
            }
            None => self.pos(),
        };
        self.events.push(Event::HomeChanged);
        Ok(())
    }

    /// Set a parameter (already decoded to engineering units) and re-tune. Returns its index.
    pub fn set_param(&mut self, name: &str, value: f64) -> Option<usize> {
        let i = self.params.set(name, value)?;
        self.tuning = Tuning::from_params(self.flavor, &self.params);
        self.apply_limits();
        Some(i)
    }
}
