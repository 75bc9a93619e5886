// The contact law's pieces on single contacts: Hertz force and its clamp, tangential spring
// projection, Coulomb sliding with the spring rescaled, the two tangential damping forms.
#include "engine/contact_law.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace dem::engine;

namespace {
ContactParams params() {
    ContactParams p;
    p.k_n = 1e5;
    p.k_t = 4e4;
    p.mu = 0.4;
    p.gamma_n = 50;
    p.gamma_t = 2;
    return p;
}
} // namespace

TEST(ContactLaw, HertzForceWithoutMotion) {
    Vec3 xi_t{};
    const ContactForce c = contact_force(params(), {0, 0, 1}, 0.01, {}, 0.5, 1e-3, xi_t);
    EXPECT_NEAR(c.f_n, 1e5 * std::pow(0.01, 1.5), 1e-9);
    EXPECT_DOUBLE_EQ(c.force.z, c.f_n);
    EXPECT_EQ(c.force.x, 0.0);
}

TEST(ContactLaw, DampingOpposesNormalMotionAndNeverAttracts) {
    Vec3 xi_t{};
    const ContactParams p = params();
    const double approach = contact_force(p, {0, 0, 1}, 0.01, {0, 0, -1}, 0.5, 1e-3, xi_t).f_n;
    const double separate = contact_force(p, {0, 0, 1}, 0.01, {0, 0, 1}, 0.5, 1e-3, xi_t).f_n;
    const double elastic = 1e5 * std::pow(0.01, 1.5);
    EXPECT_NEAR(approach, elastic + 50 * 0.1, 1e-9);
    EXPECT_NEAR(separate, elastic - 50 * 0.1, 1e-9);
    const double fast = contact_force(p, {0, 0, 1}, 0.01, {0, 0, 100}, 0.5, 1e-3, xi_t).f_n;
    EXPECT_EQ(fast, 0.0);
}

TEST(ContactLaw, SpringStaysInTheTangentPlane) {
    Vec3 xi_t{1e-4, 0, 5e-5}; // has a normal component after the normal turned
    const Vec3 n{0, 0, 1};
    contact_force(params(), n, 0.01, {0.01, 0, 0}, 0.5, 1e-3, xi_t);
    EXPECT_EQ(dot(xi_t, n), 0.0);
    EXPECT_NEAR(xi_t.x, 1e-4 + 1e-5, 1e-15);
}

TEST(ContactLaw, CoulombCapAndRescaledSpring) {
    ContactParams p = params();
    p.gamma_t = 0;
    p.gamma_n = 0;
    Vec3 xi_t{0.05, 0, 0}; // far beyond the sliding threshold
    const Vec3 n{0, 0, 1};
    const ContactForce c = contact_force(p, n, 0.01, {}, 0.5, 1e-3, xi_t);
    const double ft = std::hypot(c.force.x, c.force.y);
    EXPECT_NEAR(ft, 0.4 * c.f_n, 1e-12);
    EXPECT_LT(c.force.x, 0.0); // opposes the displacement
    // The spring now gives exactly the capped force.
    EXPECT_NEAR(p.k_t * std::sqrt(0.01) * xi_t.x, 0.4 * c.f_n, 1e-12);
    // Torque direction: n x F_t.
    EXPECT_NEAR(c.n_x_ft.y, c.force.x, 1e-12);
}

TEST(ContactLaw, TangentialDampingForms) {
    ContactParams p = params();
    p.k_t = 0;
    p.mu = 10;
    Vec3 xi_t{};
    const Vec3 v{0.1, 0, 0};
    const double viscous = contact_force(p, {0, 0, 1}, 0.01, v, 0.5, 1e-3, xi_t).force.x;
    EXPECT_NEAR(viscous, -2 * 0.1, 1e-12);
    p.tangential_damping = TangentialDamping::hertzian;
    xi_t = {};
    const double hertzian = contact_force(p, {0, 0, 1}, 0.01, v, 0.5, 1e-3, xi_t).force.x;
    EXPECT_NEAR(hertzian, -2 * 0.5 * 0.1 * 0.1, 1e-12);
}
