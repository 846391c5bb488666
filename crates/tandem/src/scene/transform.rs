//! Object-to-world transforms of the models in a scene file.
//!
//! A model's `transform` is a list of operations applied to the model in the order written: the
//! first entry acts first, so `[{ scale = 2 }, { translate = [1, 0, 0] }]` scales about the
//! origin and then moves. Angles are in degrees, counter-clockwise looking down the axis toward
//! the origin (right-handed).

use glam::{Mat3, Mat4, Vec3};
use serde::Deserialize;

/// A scale factor: one number for all axes or one per axis.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Scale {
    /// The same factor on x, y and z.
    Uniform(f32),
    /// Factors on x, y and z.
    PerAxis([f32; 3]),
}

/// One operation of a model transform, written as a one-key table (`{ rotate_y = 90 }`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum TransformOp {
    /// Move by `[x, y, z]` (scene units).
    Translate([f32; 3]),
    /// Rotate about the x axis, degrees.
    RotateX(f32),
    /// Rotate about the y axis, degrees.
    RotateY(f32),
    /// Rotate about the z axis, degrees.
    RotateZ(f32),
    /// Rotate about an arbitrary axis through the origin.
    Rotate {
        /// The axis (need not be unit length, must not be zero).
        axis: [f32; 3],
        /// The angle, degrees.
        degrees: f32,
    },
    /// Scale about the origin.
    Scale(Scale),
    /// A 4×4 affine matrix, given as four rows, acting on column vectors (`p' = M p`); the last
    /// row must be `[0, 0, 0, 1]`.
    Matrix([[f32; 4]; 4]),
}

impl TransformOp {
    /// The matrix of this operation, or why it is invalid.
    pub fn matrix(&self) -> Result<Mat4, String> {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        let m = match *self {
            TransformOp::Translate(t) => {
                if !finite(&t) {
                    return Err(format!("translate {t:?} is not finite"));
                }
                Mat4::from_translation(Vec3::from_array(t))
            }
            TransformOp::RotateX(d) | TransformOp::RotateY(d) | TransformOp::RotateZ(d)
                if !d.is_finite() =>
            {
                return Err(format!("rotation angle {d} is not finite"))
            }
            TransformOp::RotateX(d) => Mat4::from_rotation_x(d.to_radians()),
            TransformOp::RotateY(d) => Mat4::from_rotation_y(d.to_radians()),
            TransformOp::RotateZ(d) => Mat4::from_rotation_z(d.to_radians()),
            TransformOp::Rotate { axis, degrees } => {
                let Some(axis) = Vec3::from_array(axis).try_normalize() else {
                    return Err(format!("rotate axis {axis:?} is zero or not finite"));
                };
                if !degrees.is_finite() {
                    return Err(format!("rotation angle {degrees} is not finite"));
                }
                Mat4::from_axis_angle(axis, degrees.to_radians())
            }
            TransformOp::Scale(s) => {
                let v = match s {
                    Scale::Uniform(k) => Vec3::splat(k),
                    Scale::PerAxis(v) => Vec3::from_array(v),
                };
                if !v.is_finite() || v.cmpeq(Vec3::ZERO).any() {
                    return Err(format!(
                        "scale {:?} must be finite and non-zero on every axis",
                        v.to_array()
                    ));
                }
                Mat4::from_scale(v)
            }
            TransformOp::Matrix(rows) => {
                if !rows.iter().all(|r| finite(r)) {
                    return Err("matrix has non-finite entries".into());
                }
                if rows[3] != [0.0, 0.0, 0.0, 1.0] {
                    return Err(format!(
                        "matrix last row {:?} must be [0, 0, 0, 1] (only affine transforms)",
                        rows[3]
                    ));
                }
                Mat4::from_cols_array_2d(&rows).transpose()
            }
        };
        Ok(m)
    }
}

/// The matrix of a list of operations (first applied first), checked to be invertible.
pub fn compose(ops: &[TransformOp]) -> Result<Mat4, String> {
    let mut m = Mat4::IDENTITY;
    for (i, op) in ops.iter().enumerate() {
        m = op.matrix().map_err(|e| format!("transform[{i}]: {e}"))? * m;
    }
    let det = Mat3::from_mat4(m).determinant();
    if !(det.is_finite() && det.abs() > 0.0 && m.is_finite()) {
        return Err(format!(
            "the transform is singular or not finite (determinant {det})"
        ));
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_op_acts_first() {
        let m = compose(&[
            TransformOp::Scale(Scale::Uniform(2.0)),
            TransformOp::Translate([1.0, 0.0, 0.0]),
        ])
        .unwrap();
        assert_eq!(m.transform_point3(Vec3::X), Vec3::new(3.0, 0.0, 0.0));
    }

    #[test]
    fn rotations_are_counter_clockwise_degrees() {
        let m = compose(&[TransformOp::RotateZ(90.0)]).unwrap();
        assert!((m.transform_point3(Vec3::X) - Vec3::Y).length() < 1e-6);
        let r = compose(&[TransformOp::Rotate {
            axis: [0.0, 0.0, 2.0],
            degrees: 90.0,
        }])
        .unwrap();
        assert!((r.transform_point3(Vec3::X) - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn matrix_rows_act_on_column_vectors() {
        let m = compose(&[TransformOp::Matrix([
            [1.0, 0.0, 0.0, 5.0],
            [0.0, 1.0, 0.0, 6.0],
            [0.0, 0.0, 1.0, 7.0],
            [0.0, 0.0, 0.0, 1.0],
        ])])
        .unwrap();
        assert_eq!(m.transform_point3(Vec3::ZERO), Vec3::new(5.0, 6.0, 7.0));
    }

    #[test]
    fn invalid_ops_are_errors() {
        assert!(compose(&[TransformOp::Scale(Scale::Uniform(0.0))]).is_err());
        assert!(compose(&[TransformOp::Scale(Scale::PerAxis([1.0, f32::NAN, 1.0]))]).is_err());
        assert!(compose(&[TransformOp::Rotate {
            axis: [0.0; 3],
            degrees: 1.0
        }])
        .is_err());
        let e = compose(&[
            TransformOp::RotateX(1.0),
            TransformOp::Matrix([[1.0, 0.0, 0.0, 0.0]; 4]),
        ])
        .unwrap_err();
        assert!(e.contains("transform[1]") && e.contains("last row"), "{e}");
    }
}
