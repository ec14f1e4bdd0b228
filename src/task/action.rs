//! The action map: an action in [-1, 1] to a change of a joint's motor target.

use crate::config::TaskConfig;

/// Joint-target change at action 1.0 (rad) with the TCP `d` (m) from the target.
pub fn action_scale(cfg: &TaskConfig, d: f64) -> f64 {
    let far = cfg.action_scale_deg;
    if cfg.action_scale_near_deg <= 0.0 {
        return far.to_radians();
    }
    let near = cfg.action_scale_near_deg;
    let f = (d * 1000.0 / cfg.action_scale_near_mm).clamp(0.0, 1.0);
    (near + (far - near) * f).to_radians()
}

/// The action map's shape: `sign(a) |a|^p` (the identity for `p = 1`).
pub fn shape_action(a: f64, p: f64) -> f64 {
    if p == 1.0 {
        a
    } else {
        a.signum() * a.abs().powf(p)
    }
}

/// The inverse of [`shape_action`]: the action that moves by the fraction `x` of the scale.
pub fn unshape_action(x: f64, p: f64) -> f64 {
    if p == 1.0 {
        x
    } else {
        x.signum() * x.abs().powf(1.0 / p)
    }
}
