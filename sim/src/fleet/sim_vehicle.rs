//! The simulator's own vehicle behind the fleet's [`Vehicle`] trait.

use super::Vehicle;
use crate::physics::BodyState;
use crate::protocol::{LinkId, MavMessage, Outgoing, SimVehicle};

impl Vehicle for SimVehicle {
    fn sysid(&self) -> u8 {
        SimVehicle::sysid(self)
    }
    fn attach_link(&mut self, link: LinkId) {
        SimVehicle::attach_link(self, link)
    }
    fn handle(
        &mut self,
        now_us: u64,
        link: LinkId,
        sender: (u8, u8),
        msg: &MavMessage,
        out: &mut Vec<Outgoing>,
    ) {
        SimVehicle::handle(self, now_us, link, sender, msg, out)
    }
    fn step(&mut self, now_us: u64, dt: f64) {
        SimVehicle::step(self, now_us, dt)
    }
    fn poll(&mut self, now_us: u64, out: &mut Vec<Outgoing>) {
        SimVehicle::poll(self, now_us, out)
    }
    fn reboot(&mut self, now_us: u64) {
        SimVehicle::reboot(self, now_us)
    }
    fn truth(&self) -> &BodyState {
        SimVehicle::truth(self)
    }
    fn mode_name(&self) -> &str {
        SimVehicle::mode_name(self)
    }
    fn armed(&self) -> bool {
        SimVehicle::armed(self)
    }
    fn setpoints_received(&self) -> u64 {
        SimVehicle::setpoints_received(self)
    }
    fn last_setpoint_us(&self) -> Option<u64> {
        SimVehicle::last_setpoint_us(self)
    }
}
