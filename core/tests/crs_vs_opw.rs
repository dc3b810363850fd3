//! Our CRS A465 model agrees with the OPW parametrization of the same arm as
//! rs-opw-kinematics uses it (c1 = 33.02, c2 = 30.48, c3 = 33.02, c4 = 12.7 cm,
//! a1 = a2 = b = 0, offsets [0, 0, −π/2, 0, 0, 0]): T06 (ours) = T06 (OPW) · Rz(π).
//! This is the mapping the benchmark comparison relies on.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rs_opw_kinematics::kinematic_traits::Kinematics;
use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
use std::f64::consts::PI;
use teleop_core::kinematics::crs::Crs;

pub fn crs_opw() -> OPWKinematics {
    OPWKinematics::new(Parameters {
        a1: 0.0,
        a2: 0.0,
        b: 0.0,
        c1: 33.02,
        c2: 30.48,
        c3: 33.02,
        c4: 12.7,
        offsets: [0.0, 0.0, -PI / 2.0, 0.0, 0.0, 0.0],
        sign_corrections: [1; 6],
        dof: 6,
    })
}

#[test]
fn our_fk_matches_the_opw_model_of_the_same_arm() {
    let ours = Crs::default();
    let opw = crs_opw();
    for k in 0..50 {
        let t = k as f64 * 0.37;
        let q = [
            0.9 * t.sin(),
            0.6 * t.cos(),
            0.5 * (1.3 * t).sin(),
            1.5 * t.cos(),
            0.2 + t.sin(),
            -t,
        ];
        let a = ours.fk(&q);
        let p = opw.forward(&q);
        let (x, y, z) = (p.translation.x, p.translation.y, p.translation.z);
        let (qx, qy, qz, qw) = (p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w);
        let r =
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz))
                .to_rotation_matrix();
        let rz_pi = Rotation3::from_matrix_unchecked(Matrix3::new(
            -1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0,
        ));
        let r = r * rz_pi;
        assert!(
            (a.translation.vector - Vector3::new(x, y, z)).norm() < 1e-9,
            "position at {q:?}"
        );
        assert!(
            (a.rotation.matrix() - r.matrix()).norm() < 1e-9,
            "rotation at {q:?}"
        );
    }
}
