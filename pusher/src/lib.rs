//! # cpe-pusher: the pushing controller, sans-IO
//!
//! A two-wheeled robot pushes a box along a path, steering on cpe's own estimates of where the
//! box touches the bumper and where the robot is. This crate is the controller as plain math: a
//! [`Pusher`] is built from a path ([`cpe_protocol::push::PathMsg`]) and a [`PusherConfig`], and
//! each control tick [`Pusher::tick`] takes the time and the newest
//! [`cpe_protocol::msg::PoseMsg`] and [`cpe_protocol::msg::ContactMsg`] and returns an
//! [`Output`]: the body twist to command (always within `[limits]`), the mode (approach, push,
//! recover, done, failed), the path progress and errors, and the box estimate. It reads no clock
//! and does no I/O; a service around it only moves messages (`PUSHER.md`).
//!
//! Data flows: pose + contact → the box's centre ([`law::box_centre`]) → its projection onto the
//! [`path::Path`] → the law's curvature ([`law::curvature`], bounded by the stable-pushing region,
//! [`law::bound_curvature`]) + the depth dither ([`dither`]) → a speed from the estimate's
//! `std_m` → [`limits::limit`] → the twist.
//!
//! * [`path`]: the path's geometry (lines and arcs by arc length, the projection).
//! * [`law`]: the steering laws and the stable-pushing region.
//! * [`dither`]: the curvature dither that makes the box's depth visible.
//! * [`limits`]: holding a twist to `[limits]`.
//! * `service` (feature `app`): `cpe-pusher run`, the controller as a Zenoh service.

pub mod dither;
pub mod law;
pub mod limits;
pub mod path;
mod pusher;
#[cfg(feature = "app")]
pub mod service;

pub use crate::law::{Law, LawGains, StableBound};
pub use crate::limits::Twist;
pub use crate::pusher::{Output, PathErrors, Pusher, PusherConfig, PusherError};
