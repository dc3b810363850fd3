//! The inverse Jacobian chain J⁻¹ = T6·T4·T2·T1 (3.13–3.39) and the force
//! Jacobian Jᵀ = (J⁻¹)⁺ᵀ (3.41).
//!
//! The chain is evaluated block by block instead of as full 9×9 products (the
//! zero blocks of T2, T4 and T6 are skipped), which gives the same matrix:
//! - T1 (3.14): Ȯ5 = Ȯ8 + l8·S(j8)·ω8 for the top tip, Ȯ5b = Ȯ8 − l8b·S(j8)·ω8
//!   for the bottom tip (l8b = tip_separation − l8, = l8 by default as printed);
//! - T2 (3.15, 3.16): θ̇ = T3·Ȯ5 with T3 = [k1×(O4−O1) k4×(O4−O1) k4×(O4−O3)]⁻¹;
//! - T4 (3.17): ⁵ω8 = ω8 − T5·θ̇ with T5 = [k1 k4 k4];
//! - T6: T7 (3.19, 3.36) maps θ̇ to q̇ with V1, V2 of (3.34), (3.35), and q̇4 is
//!   the first row of T8·⁵ω8 with T8 = [k5 k6 k7]⁻¹ (3.37, 3.38).
//!
//! # V1, V2
//! Differentiating the loop closure O1 + l2·e(q3) + l3·e(q3+θ3) = P5 + l5·e(q2) +
//! l4·e(ψ4) and eliminating ψ̇4 with a 2-D cross product against (P − O4) gives
//! θ̇3 = V1·q̇2 + V2·q̇3 with V1 = kᵀ((O4 − P5) × (P − O4))/Δ,
//! V2 = −kᵀ((O2 − O1) × (P − O4))/Δ − 1, Δ = kᵀ((P − O2) × (P − O4)); V1 is (3.34)
//! with the thesis's labels (its Õ5, Õ4, Õ3, Õ2 are P5, O4, P, O2); V2 comes from
//! the same loop closure instead of the thesis's special case θ1 = 0 behind (3.35)
//! (whose printed form depends on the unavailable figure 3.11), and is checked,
//! with the whole chain, against central differences of the inverse kinematics.
//! T7 is applied multiplied through by Δ, q̇2 = (Δ·θ̇3 + (cₐ + Δ)·θ̇2)/c_b,
//! which stays finite where the distal links align (Δ → 0); (3.19) as printed has
//! V1 where 1/V1 belongs.
//!
//! # Moore–Penrose inverse and damping
//! With H = J⁻¹ (7×6, full column rank away from singularities),
//! Jᵀ = (H⁺)ᵀ = H·(HᵀH)⁻¹ (3.41). The 6×6 normal matrix N = HᵀH is factored by
//! Cholesky (static nalgebra types, no allocation); it is well conditioned inside
//! the dexterous workspace, and in cm its entries are of comparable size (thesis
//! 5.6 item 1). Below the dexterity threshold Tikhonov damping scaled by the
//! diagonal, N + μ·diag(N) with μ = μmax·(1 − m/m₀)², keeps Jᵀ bounded where the
//! undamped terms grow without bound (5.6 item 3). Inside the dexterous workspace
//! μ = 0, so τ·q̇ = F·ẋ holds exactly for q̇ = J⁻¹ẋ.

use super::fk::{Forward, LegFrames, cross2};
use super::{PantographError, PantographGeometry, PantographState};
use nalgebra::{Cholesky, Matrix3, Matrix6, SMatrix, Vector3};

type Rows3x6 = SMatrix<f64, 3, 6>;

/// S(v), the skew tensor of (3.14): S(v)·w = v × w.
#[inline]
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Smallest |det T3⁻¹| (cm³) and |c_b| (cm²) for which the chain is evaluated.
const DET_EPS: f64 = 1e-12;

/// θ̇ = T3·[I | ±l·S(j8)]·ẋ for one pantograph (T2·T1 restricted to its rows), and
/// the T7 coefficients (Δ, cₐ, c_b).
fn leg_rows(
    leg: &LegFrames,
    lever: &Matrix3<f64>,
    what: &'static str,
) -> Result<(Rows3x6, [f64; 3]), PantographError> {
    let r1 = leg.tip - leg.o1;
    let r3 = leg.tip - leg.elbow;
    let jv = Matrix3::from_columns(&[leg.k1.cross(&r1), leg.k4.cross(&r1), leg.k4.cross(&r3)]);
    let det = jv.determinant();
    if det.abs() < DET_EPS {
        return Err(PantographError::Singular { what, value: det });
    }
    let t3 = jv
        .try_inverse()
        .ok_or(PantographError::Singular { what, value: det })?;
    let mut rows = Rows3x6::zeros();
    rows.fixed_view_mut::<3, 3>(0, 0).copy_from(&t3);
    rows.fixed_view_mut::<3, 3>(0, 3).copy_from(&(t3 * lever));
    let (o1, a, b, p, p5) = ([0.0, 0.0], leg.a, leg.b, leg.p, leg.p5);
    let pb = [p[0] - b[0], p[1] - b[1]];
    let delta = cross2([p[0] - a[0], p[1] - a[1]], pb);
    let ca = cross2([a[0] - o1[0], a[1] - o1[1]], pb);
    let cb = cross2([b[0] - p5[0], b[1] - p5[1]], pb);
    if cb.abs() < DET_EPS {
        return Err(PantographError::Singular {
            what: "V1 = 0 (links l5, l4 aligned)",
            value: cb,
        });
    }
    Ok((rows, [delta, ca, cb]))
}

/// T7 (3.36): (θ̇1, θ̇2, θ̇3) → (q̇1, q̇2, q̇3), written into rows `at..at+3`.
fn apply_t7(out: &mut SMatrix<f64, 7, 6>, at: usize, rows: &Rows3x6, t7: [f64; 3]) {
    let [delta, ca, cb] = t7;
    for c in 0..6 {
        let (th1, th2, th3) = (rows[(0, c)], rows[(1, c)], rows[(2, c)]);
        out[(at, c)] = th1;
        out[(at + 1, c)] = (delta * th3 + (ca + delta) * th2) / cb;
        out[(at + 2, c)] = th2;
    }
}

/// Dexterity index (see [`PantographState::dexterity`]).
fn dexterity(g: &PantographGeometry, f: &Forward) -> f64 {
    let leg_index = |l: &LegFrames| {
        let (a, b, p, p5) = (l.a, l.b, l.p, l.p5);
        let pb = [p[0] - b[0], p[1] - b[1]];
        let distal = cross2([p[0] - a[0], p[1] - a[1]], pb).abs() / (g.l3 * g.l4);
        let other = cross2([b[0] - p5[0], b[1] - p5[1]], pb).abs() / (g.l5 * g.l4);
        let reach = l.r / (g.l2 + g.l3);
        l.sin_t3.abs().min(distal).min(other).min(reach)
    };
    leg_index(&f.top)
        .min(leg_index(&f.bottom))
        .min(f.cos_q5.abs())
        .min(f.cos_q6.abs())
        .clamp(0.0, 1.0)
}

/// J⁻¹ (3.39) at the configuration `f`.
pub(super) fn inverse_jacobian(
    g: &PantographGeometry,
    f: &Forward,
) -> Result<SMatrix<f64, 7, 6>, PantographError> {
    let s = skew(&f.j8);
    let (top, t7) = leg_rows(&f.top, &(s * g.l8), "top pseudo-serial arm (T3)")?;
    let (bottom, t7b) = leg_rows(
        &f.bottom,
        &(s * -(g.tip_separation - g.l8)),
        "bottom pseudo-serial arm (T3b)",
    )?;
    // T4 (3.17): ⁵ω8 = ω8 − k1·θ̇1 − k4·(θ̇2 + θ̇3), as rows over ẋ.
    let mut w = Rows3x6::zeros();
    for c in 0..6 {
        let th1 = top[(0, c)];
        let th23 = top[(1, c)] + top[(2, c)];
        for i in 0..3 {
            let id = if c == 3 + i { 1.0 } else { 0.0 };
            w[(i, c)] = id - f.top.k1[i] * th1 - f.top.k4[i] * th23;
        }
    }
    // First row of T8 = [k5 k6 k7]⁻¹ (3.37, 3.38): (k6 × k7)ᵀ / det.
    let n67 = f.k6.cross(&f.k7);
    let det8 = f.k5.dot(&n67);
    if det8.abs() < DET_EPS {
        return Err(PantographError::Singular {
            what: "handle joints (T8)",
            value: det8,
        });
    }
    let t8_row = n67 / det8;
    // T6 (3.39).
    let mut j_inv = SMatrix::<f64, 7, 6>::zeros();
    apply_t7(&mut j_inv, 0, &top, t7);
    apply_t7(&mut j_inv, 3, &bottom, t7b);
    for c in 0..6 {
        j_inv[(6, c)] = t8_row.x * w[(0, c)] + t8_row.y * w[(1, c)] + t8_row.z * w[(2, c)];
    }
    Ok(j_inv)
}

/// J⁻¹ (3.39) and Jᵀ (3.41) at the configuration `f`.
pub(super) fn state(
    g: &PantographGeometry,
    f: &Forward,
) -> Result<PantographState, PantographError> {
    let j_inv = inverse_jacobian(g, f)?;

    // Jᵀ = H·(HᵀH + μ·diag)⁻¹ (3.41) by Cholesky of the normal matrix.
    let m = dexterity(g, f);
    let m0 = g.dexterity_threshold;
    let dexterous = m >= m0;
    let mut damping = if dexterous {
        0.0
    } else {
        g.max_damping * (1.0 - m / m0).powi(2)
    };
    let n: Matrix6<f64> = j_inv.transpose() * j_inv;
    let mut jt = None;
    for _ in 0..3 {
        let mut nd = n;
        for i in 0..6 {
            nd[(i, i)] += damping * n[(i, i)] + f64::MIN_POSITIVE;
        }
        if let Some(ch) = Cholesky::new(nd) {
            let x = ch.solve(&j_inv.transpose()); // 6×7 = N⁻¹·Hᵀ
            jt = Some(x.transpose());
            break;
        }
        // Not positive definite in floating point: damp harder and retry.
        damping = (damping * 10.0).max(1e-9);
    }
    let jt = jt.ok_or_else(|| PantographError::Singular {
        what: "normal matrix of J⁻¹ not positive definite",
        value: n.determinant(),
    })?;
    if !(j_inv.iter().all(|v| v.is_finite()) && jt.iter().all(|v| v.is_finite())) {
        return Err(PantographError::Singular {
            what: "Jacobian not finite (measure: dexterity index)",
            value: m,
        });
    }
    Ok(PantographState {
        pose: f.pose,
        j_inv,
        jt,
        dexterous,
        dexterity: m,
        damping,
    })
}

#[cfg(test)]
mod tests {
    use super::super::{Pantograph, fk};
    use super::*;
    use nalgebra::{SMatrix, Vector3};

    type M9x6 = SMatrix<f64, 9, 6>;
    type M9 = SMatrix<f64, 9, 9>;
    type M7x9 = SMatrix<f64, 7, 9>;

    /// J⁻¹ alone (the device's motor map) is the J⁻¹ of the full state, bit for bit.
    #[test]
    fn inverse_jacobian_alone_equals_that_of_the_full_state() {
        let p = Pantograph::default();
        for (dx, dy, dz, tilt) in [
            (0.0, 0.0, 0.0, 0.0),
            (2.0, -3.0, 1.5, 0.2),
            (-4.0, 4.0, -3.0, -0.3),
        ] {
            let mut pose = p.home_pose();
            pose.translation.vector += Vector3::new(dx, dy, dz);
            pose.rotation =
                nalgebra::Rotation3::from_euler_angles(tilt, -0.5 * tilt, tilt) * pose.rotation;
            let q = p.ik(&pose).unwrap();
            assert_eq!(
                p.inverse_jacobian(&q).unwrap(),
                p.fk_jacobian(&q).unwrap().j_inv
            );
        }
    }

    /// The block-wise evaluation equals the literal product T6·T4·T2·T1 (3.39)
    /// with every matrix built in full as printed (T7 with 1/V1, see module docs).
    #[test]
    fn blockwise_chain_equals_full_product_t6_t4_t2_t1() {
        let p = Pantograph::default();
        let mut pose = p.home_pose();
        pose.translation.vector += Vector3::new(2.0, -3.0, 1.5);
        pose.rotation = nalgebra::Rotation3::from_euler_angles(0.2, -0.1, 0.25) * pose.rotation;
        let q = p.ik(&pose).unwrap();
        let g = &p.geometry;
        let f = fk::forward(g, &q).unwrap();
        let s = skew(&f.j8);
        let eye = Matrix3::identity();
        // T1 (3.14).
        let mut t1 = M9x6::zeros();
        t1.fixed_view_mut::<3, 3>(0, 0).copy_from(&eye);
        t1.fixed_view_mut::<3, 3>(0, 3).copy_from(&(s * g.l8));
        t1.fixed_view_mut::<3, 3>(3, 0).copy_from(&eye);
        t1.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(s * -(g.tip_separation - g.l8)));
        t1.fixed_view_mut::<3, 3>(6, 3).copy_from(&eye);
        // T2 (3.15) with T3 (3.16).
        let t3 = |l: &LegFrames| {
            let r1 = l.tip - l.o1;
            let r3 = l.tip - l.elbow;
            Matrix3::from_columns(&[l.k1.cross(&r1), l.k4.cross(&r1), l.k4.cross(&r3)])
                .try_inverse()
                .unwrap()
        };
        let mut t2 = M9::zeros();
        t2.fixed_view_mut::<3, 3>(0, 0).copy_from(&t3(&f.top));
        t2.fixed_view_mut::<3, 3>(3, 3).copy_from(&t3(&f.bottom));
        t2.fixed_view_mut::<3, 3>(6, 6).copy_from(&eye);
        // T4 (3.17) with T5 = [k1 k4 k4].
        let t5 = Matrix3::from_columns(&[f.top.k1, f.top.k4, f.top.k4]);
        let mut t4 = M9::identity();
        t4.fixed_view_mut::<3, 3>(6, 0).copy_from(&(-t5));
        // T6 with T7 (3.36) from V1, V2 (3.34, 3.35) and iᵀT8 (3.37, 3.38).
        let t7 = |l: &LegFrames| {
            let pb = [l.p[0] - l.b[0], l.p[1] - l.b[1]];
            let delta = cross2([l.p[0] - l.a[0], l.p[1] - l.a[1]], pb);
            let v1 = cross2([l.b[0] - l.p5[0], l.b[1] - l.p5[1]], pb) / delta;
            let v2 = -cross2(l.a, pb) / delta - 1.0;
            Matrix3::new(1.0, 0.0, 0.0, 0.0, -v2 / v1, 1.0 / v1, 0.0, 1.0, 0.0)
        };
        let t8 = Matrix3::from_columns(&[f.k5, f.k6, f.k7])
            .try_inverse()
            .unwrap();
        let mut t6 = M7x9::zeros();
        t6.fixed_view_mut::<3, 3>(0, 0).copy_from(&t7(&f.top));
        t6.fixed_view_mut::<3, 3>(3, 3).copy_from(&t7(&f.bottom));
        t6.fixed_view_mut::<1, 3>(6, 6).copy_from(&t8.row(0));
        let full = t6 * t4 * t2 * t1;
        let st = state(g, &f).unwrap();
        assert!(
            (full - st.j_inv).norm() < 1e-12 * full.norm(),
            "full {full} blockwise {}",
            st.j_inv
        );
    }
}
