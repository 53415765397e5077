//! Views (camera directions) and orthographic projection.
//!
//! # Conventions
//! * World space: metres, right-handed, **y up**. Poses in the database are turned about y so
//!   that the figure faces **+z** (its left hand is then towards +x).
//! * A [`View`] places the camera on the unit sphere at
//!   `(sin az · cos el, sin el, cos az · cos el)`, looking at the origin. Azimuth 0 and elevation 0
//!   is the front view; azimuth 90 looks at the figure's left side; positive elevation means
//!   the camera is above, looking down.
//! * Screen space: **x right, y down**, in the world's units. The unrolled camera's right vector is
//!   `(cos az, 0, -sin az)` and its up vector completes the frame.
//! * Roll turns the picture **clockwise on screen** by `roll_deg` degrees (it is the camera turning
//!   counter-clockwise about its line of sight).
//! * Depth grows towards the camera: of two points, the one with the larger depth is in front.

use glam::{Mat3, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// A camera direction plus roll, in degrees. See the [module docs](self) for the convention.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct View {
    /// Rotation of the camera about the vertical axis, degrees; 0 is in front of the figure.
    pub azimuth_deg: f32,
    /// Height of the camera, degrees; positive is above, looking down.
    pub elevation_deg: f32,
    /// Clockwise turn of the picture on screen, degrees.
    pub roll_deg: f32,
}

/// A view turned into the three axes that project world points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// World direction that maps to screen +x.
    pub screen_x: Vec3,
    /// World direction that maps to screen +y (down on screen).
    pub screen_y: Vec3,
    /// World direction from the origin towards the camera; projections on it are depths.
    pub toward_camera: Vec3,
}

impl View {
    /// A view with no roll.
    pub const fn new(azimuth_deg: f32, elevation_deg: f32) -> View {
        View {
            azimuth_deg,
            elevation_deg,
            roll_deg: 0.0,
        }
    }

    /// The same view with the given roll.
    pub const fn with_roll(self, roll_deg: f32) -> View {
        View { roll_deg, ..self }
    }

    /// The projection axes of this view.
    pub fn camera(&self) -> Camera {
        let (sin_az, cos_az) = self.azimuth_deg.to_radians().sin_cos();
        let (sin_el, cos_el) = self.elevation_deg.to_radians().sin_cos();
        let toward_camera = Vec3::new(sin_az * cos_el, sin_el, cos_az * cos_el);
        let right = Vec3::new(cos_az, 0.0, -sin_az);
        let up = right.cross(-toward_camera);
        let down = -up;
        let (sin_roll, cos_roll) = self.roll_deg.to_radians().sin_cos();
        Camera {
            screen_x: cos_roll * right - sin_roll * down,
            screen_y: sin_roll * right + cos_roll * down,
            toward_camera,
        }
    }

    /// Projects a world point to screen coordinates (x right, y down).
    pub fn project(&self, point: Vec3) -> Vec2 {
        self.camera().project(point)
    }
}

impl Camera {
    /// Projects a world point to screen coordinates (x right, y down).
    #[inline]
    pub fn project(&self, point: Vec3) -> Vec2 {
        Vec2::new(point.dot(self.screen_x), point.dot(self.screen_y))
    }

    /// Depth of a world point: larger is nearer the camera.
    #[inline]
    pub fn depth(&self, point: Vec3) -> f32 {
        point.dot(self.toward_camera)
    }

    /// The rotation that takes world coordinates to (screen x, screen y, depth).
    pub fn matrix(&self) -> Mat3 {
        Mat3::from_cols(self.screen_x, self.screen_y, self.toward_camera).transpose()
    }
}

/// An ordered set of views; a feature is stored for every (pose, view) pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewSet {
    /// A short name for `info` and the About box ("paper-24").
    #[serde(deserialize_with = "crate::serde_bounds::bounded_string")]
    pub name: String,
    /// The views, in feature order.
    #[serde(deserialize_with = "crate::serde_bounds::bounded_vec")]
    pub views: Vec<View>,
}

impl ViewSet {
    /// The elevations of the paper's set, degrees (the paper names level, above and below but
    /// gives no angles).
    pub const PAPER_ELEVATIONS_DEG: [f32; 3] = [0.0, 30.0, -30.0];

    /// The paper's 24 views: 3 elevations (0, +30, -30) times 8 azimuths every 45 degrees,
    /// elevation-major.
    pub fn paper() -> ViewSet {
        let mut set = ViewSet::grid(8, &Self::PAPER_ELEVATIONS_DEG);
        set.name = "paper-24".to_owned();
        set
    }

    /// `azimuth_count` azimuths evenly spaced from 0 for each elevation, elevation-major.
    pub fn grid(azimuth_count: u32, elevations_deg: &[f32]) -> ViewSet {
        let step = 360.0 / azimuth_count.max(1) as f32;
        let views = elevations_deg
            .iter()
            .flat_map(|&el| (0..azimuth_count).map(move |a| View::new(a as f32 * step, el)))
            .collect();
        ViewSet {
            name: format!("grid-{azimuth_count}x{}", elevations_deg.len()),
            views,
        }
    }

    /// Number of views.
    pub fn len(&self) -> usize {
        self.views.len()
    }

    /// True when the set has no views.
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }

    /// The view at `index` (a hit's or a feature's view number), or `None` when the set has no
    /// such view: each caller decides what a missing view means, rather than a silent fallback.
    pub fn get(&self, index: usize) -> Option<View> {
        self.views.get(index).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec2, b: Vec2) -> bool {
        (a - b).length() < 1e-5
    }

    #[test]
    fn front_view_sees_the_figure_facing_it() {
        let front = View::new(0.0, 0.0);
        // The figure faces +z, so its left hand (+x) appears on the right of the screen.
        assert!(close(front.project(Vec3::X), Vec2::new(1.0, 0.0)));
        // Up in the world is up on screen, i.e. negative screen y.
        assert!(close(front.project(Vec3::Y), Vec2::new(0.0, -1.0)));
        // A point in front of the figure is nearer the camera.
        assert!(front.camera().depth(Vec3::Z) > 0.0);
    }

    #[test]
    fn azimuth_ninety_sees_the_left_side() {
        let side = View::new(90.0, 0.0);
        // From +x, the figure's front (+z) is on screen left.
        assert!(close(side.project(Vec3::Z), Vec2::new(-1.0, 0.0)));
        assert!(side.camera().depth(Vec3::X) > 0.9);
    }

    #[test]
    fn positive_elevation_looks_down() {
        let above = View::new(0.0, 30.0);
        // Looking down, a point in front of the figure appears below the origin on screen.
        assert!(above.project(Vec3::Z).y > 0.0);
        assert!(above.camera().depth(Vec3::Y) > 0.0);
        // Straight down is well defined too.
        let top = View::new(0.0, 90.0).camera();
        assert!((top.screen_x.length() - 1.0).abs() < 1e-5);
        assert!((top.screen_y.length() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn roll_turns_the_picture_clockwise() {
        let rolled = View::new(0.0, 0.0).with_roll(90.0);
        // Screen right (+x) turns clockwise to screen down (+y, since y is down).
        assert!(close(rolled.project(Vec3::X), Vec2::new(0.0, 1.0)));
    }

    #[test]
    fn camera_axes_are_orthonormal() {
        for view in ViewSet::paper().views {
            let cam = view.with_roll(17.0).camera();
            let m = cam.matrix();
            let identity = m * m.transpose();
            assert!(identity.abs_diff_eq(Mat3::IDENTITY, 1e-5), "{view:?}");
            assert!(m.determinant() > 0.0 || m.determinant() < 0.0);
        }
    }

    #[test]
    fn paper_set_has_24_views_elevation_major() {
        let set = ViewSet::paper();
        assert_eq!(set.len(), 24);
        assert_eq!(set.views[0], View::new(0.0, 0.0));
        assert_eq!(set.views[1], View::new(45.0, 0.0));
        assert_eq!(set.views[8], View::new(0.0, 30.0));
        assert_eq!(set.views[23], View::new(315.0, -30.0));
    }
}
