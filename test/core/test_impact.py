"""Laws of the Chatterjee–Ruina impact law (DESIGN §3) over seeded batches of random contacts.

The reference quantities (P_I, P_II, the candidate Pbar) are recomputed here with
``numpy.linalg`` rather than taken from the module, so the module's analytic 2x2 inverse and its
guarded division are checked against an independent computation.
"""

from dataclasses import dataclass

import numpy as np
import pytest

from planar_batting_ros.core.impact import (
    apply_impulse,
    impact_impulse,
    impulse_noise,
    local_inverse_mass,
)
from planar_batting_ros.errors import PlanarBattingError

# A division by zero or an invalid value anywhere in the law must fail the test, not warn.
pytestmark = pytest.mark.filterwarnings("error")

BATCH = 20_000
SEEDS = (0, 1, 2)
RTOL = 1e-9


@dataclass
class Contacts:
    """A batch of object-surface contacts and the object's motion just before impact."""

    relative_velocity: np.ndarray  # (N, 2) contact point, object minus surface [m/s]
    normal: np.ndarray  # (N, 2) unit, surface -> object
    offset: np.ndarray  # (N, 2) contact point minus centre of mass [m]
    mass: np.ndarray  # (N,) [kg]
    inertia: np.ndarray  # (N,) [kg m^2]
    restitution: np.ndarray  # (N,)
    tangential_restitution: np.ndarray  # (N,)
    friction: np.ndarray  # (N,)
    velocity: np.ndarray  # (N, 2) object's centre of mass [m/s]
    angular_velocity: np.ndarray  # (N,) [rad/s]
    surface_velocity: np.ndarray  # (N, 2) surface's contact point [m/s]

    def impulse(self):
        return impact_impulse(self.relative_velocity, self.normal, self.offset, self.mass,
                              self.inertia, self.restitution, self.tangential_restitution,
                              self.friction)

    def after(self, impulse):
        """Object's (velocity, angular velocity, contact-point relative velocity) after impulse."""
        velocity, angular_velocity = apply_impulse(self.velocity, self.angular_velocity, impulse,
                                                   self.offset, self.mass, self.inertia)
        relative = contact_velocity(velocity, angular_velocity, self.offset,
                                    self.surface_velocity)
        return velocity, angular_velocity, relative

    def kinetic_energy(self, velocity, angular_velocity):
        """Kinetic energy [J] in the frame translating with the surface's contact point."""
        relative = velocity - self.surface_velocity
        translation = 0.5 * self.mass * np.sum(relative**2, axis=1)
        return translation + 0.5 * self.inertia * angular_velocity**2

    def velocity_scale(self):
        """Size of the velocities entering V [m/s], the scale for rounding tolerances."""
        spin = np.abs(self.angular_velocity) * np.linalg.norm(self.offset, axis=1)
        return (np.linalg.norm(self.relative_velocity, axis=1) + spin
                + np.linalg.norm(self.velocity - self.surface_velocity, axis=1))


def perp(vectors):
    return np.stack((-vectors[:, 1], vectors[:, 0]), axis=-1)


def cross(a, b):
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def dot(a, b):
    return np.sum(a * b, axis=1)


def tangential_norm(normal, vectors):
    """``||P - n n^T P||`` written as in the paper."""
    return np.linalg.norm(vectors - normal * dot(normal, vectors)[:, None], axis=1)


def contact_velocity(velocity, angular_velocity, offset, surface_velocity):
    return velocity + angular_velocity[:, None] * perp(offset) - surface_velocity


def random_contacts(seed, count=BATCH):
    """Approaching contacts over the ranges of the world, with edge cases mixed in.

    Every tenth row from the first is frictionless, from the second has e_t = -1, from the third is
    perfectly plastic and sticking (e = e_t = 0), from the fourth perfectly elastic (e = e_t = 1),
    from the fifth head-on (centre of mass on the normal, V along it), from the sixth grazing
    (n^T V a millionth of |V|), and from the seventh rough and elastic (mu = 2, e_t = 1).
    """
    rng = np.random.default_rng(seed)
    angle = rng.uniform(-np.pi, np.pi, count)
    normal = np.stack((np.cos(angle), np.sin(angle)), axis=-1)
    radius = 0.8 * np.sqrt(rng.uniform(0.0, 1.0, count))
    offset_angle = rng.uniform(-np.pi, np.pi, count)
    offset = radius[:, None] * np.stack((np.cos(offset_angle), np.sin(offset_angle)), axis=-1)
    mass = 10.0 ** rng.uniform(-3.0, -2.0, count)
    # Radius of gyration of bodies about 1 m across: 0.35 m for the disk, 0.41 m for the ellipse.
    inertia = mass * rng.uniform(0.2, 0.45, count) ** 2
    velocity = rng.normal(0.0, 2.0, (count, 2))
    restitution = rng.uniform(0.0, 1.0, count)
    tangential_restitution = rng.uniform(-1.0, 1.0, count)
    friction = rng.uniform(0.0, 2.0, count)

    friction[0::10] = 0.0
    tangential_restitution[1::10] = -1.0
    restitution[2::10], tangential_restitution[2::10] = 0.0, 0.0
    restitution[3::10], tangential_restitution[3::10] = 1.0, 1.0
    offset[4::10] = -radius[4::10, None] * normal[4::10]
    velocity[4::10] = -np.abs(velocity[4::10, :1]) * normal[4::10]
    tangent = perp(normal[5::10])
    speed = np.linalg.norm(velocity[5::10], axis=1, keepdims=True)
    velocity[5::10] = speed * (tangent - 1e-6 * normal[5::10])
    friction[6::10], tangential_restitution[6::10] = 2.0, 1.0

    # Reflect receding velocities so that every contact approaches.
    normal_velocity = dot(normal, velocity)
    velocity -= 2.0 * np.maximum(normal_velocity, 0.0)[:, None] * normal

    angular_velocity = rng.normal(0.0, 2.0, count)
    surface_velocity = rng.normal(0.0, 3.0, (count, 2))
    body_velocity = surface_velocity + velocity - angular_velocity[:, None] * perp(offset)
    return Contacts(velocity, normal, offset, mass, inertia, restitution, tangential_restitution,
                    friction, body_velocity, angular_velocity, surface_velocity)


def reference_impulses(contacts):
    """(P_I, P_II, Pbar) of Eqs. (1)-(3), via numpy.linalg; each (N, 2)."""
    inverse_mass = local_inverse_mass(contacts.offset, contacts.mass, contacts.inertia)
    n, v = contacts.normal, contacts.relative_velocity
    compliance = np.einsum("ni,nij,nj->n", n, inverse_mass, n)
    plastic = -(dot(n, v) / compliance)[:, None] * n
    sticking = -np.linalg.solve(inverse_mass, v[:, :, None])[:, :, 0]
    candidate = ((1.0 + contacts.restitution)[:, None] * plastic
                 + (1.0 + contacts.tangential_restitution)[:, None] * (sticking - plastic))
    return plastic, sticking, candidate


def literal_misprint_impulse(contacts):
    """Eqs. (3)-(5) exactly as printed, with ``n n^T P_II`` in the cone test; (N, 2)."""
    plastic, sticking, candidate = reference_impulses(contacts)
    n, e, e_t, mu = (contacts.normal, contacts.restitution, contacts.tangential_restitution,
                     contacts.friction)
    misprinted = (np.linalg.norm(candidate - n * dot(n, sticking)[:, None], axis=1)
                  <= mu * dot(n, candidate))
    projected = (mu * (1.0 + e) * dot(n, plastic)
                 / (tangential_norm(n, sticking) - mu * dot(n, sticking - plastic)))
    k = np.where(misprinted, 1.0 + e_t, projected)
    return (1.0 + e)[:, None] * plastic + k[:, None] * (sticking - plastic)


@pytest.fixture(params=SEEDS, ids=lambda seed: f"seed{seed}")
def contacts(request):
    return random_contacts(request.param)


def test_no_impulse_when_bodies_separate_or_slide(contacts):
    receding = contacts.relative_velocity - 2.0 * (
        dot(contacts.normal, contacts.relative_velocity)[:, None] * contacts.normal)
    receding[::7] = [3.0, 0.0]  # exactly sliding along a floor, n^T V == 0
    normal = contacts.normal.copy()
    normal[::7] = [0.0, 1.0]
    assert np.all(dot(normal, receding) >= 0.0)
    impulse = impact_impulse(receding, normal, contacts.offset, contacts.mass, contacts.inertia,
                             contacts.restitution, contacts.tangential_restitution,
                             contacts.friction)
    assert np.array_equal(impulse, np.zeros_like(impulse))


def test_approaching_contacts_get_a_pushing_impulse(contacts):
    impulse = contacts.impulse()
    assert np.all(dot(contacts.normal, impulse) > 0.0)


def test_normal_velocity_after_is_minus_e_times_before(contacts):
    _, _, after = contacts.after(contacts.impulse())
    before_normal = dot(contacts.normal, contacts.relative_velocity)
    after_normal = dot(contacts.normal, after)
    error = np.abs(after_normal + contacts.restitution * before_normal)
    assert np.all(error <= RTOL * contacts.velocity_scale())


def test_impulse_lies_in_friction_cone(contacts):
    impulse = contacts.impulse()
    size = np.linalg.norm(impulse, axis=1)
    normal_part = dot(contacts.normal, impulse)
    assert np.all(normal_part >= -RTOL * size)
    excess = tangential_norm(contacts.normal, impulse) - contacts.friction * normal_part
    assert np.all(excess <= RTOL * size)


def test_kinetic_energy_never_grows(contacts):
    velocity, angular_velocity, _ = contacts.after(contacts.impulse())
    before = contacts.kinetic_energy(contacts.velocity, contacts.angular_velocity)
    after = contacts.kinetic_energy(velocity, angular_velocity)
    assert np.all(after <= before * (1.0 + RTOL))


def test_impulse_is_the_candidate_limited_to_the_cone(contacts):
    """P = (1+e) P_I + k (P_II - P_I) with k = 1 + e_t in the cone, else on the cone's surface."""
    plastic, sticking, candidate = reference_impulses(contacts)
    impulse = contacts.impulse()
    n, e, e_t, mu = (contacts.normal, contacts.restitution, contacts.tangential_restitution,
                     contacts.friction)
    direction = sticking - plastic
    # Head-on impacts have no tangential direction to weigh; the plastic tests cover them.
    weighed = np.linalg.norm(direction, axis=1) > 1e-6 * np.linalg.norm(sticking, axis=1)
    assert np.count_nonzero(weighed) > 0.8 * len(weighed)
    base = (1.0 + e)[:, None] * plastic
    k = dot(impulse - base, direction) / np.where(weighed, dot(direction, direction), 1.0)
    k, direction, base, impulse = k[weighed], direction[weighed], base[weighed], impulse[weighed]
    size = np.linalg.norm(impulse, axis=1)
    assert np.all(np.linalg.norm(impulse - base - k[:, None] * direction, axis=1) <= RTOL * size)

    stick = (1.0 + e_t)[weighed]
    assert np.all(k >= -1e-8) and np.all(k <= stick + 1e-8)
    in_cone = (tangential_norm(n, candidate) <= mu * dot(n, candidate))[weighed]
    assert np.all(np.abs(k[in_cone] - stick[in_cone]) <= 1e-8)
    projected = k < stick - 1e-8
    assert np.count_nonzero(projected) > 0.1 * len(k)
    on_surface = (tangential_norm(n[weighed], impulse) - mu[weighed] * dot(n[weighed], impulse))
    assert np.all(np.abs(on_surface[projected]) <= RTOL * size[projected])


@pytest.mark.parametrize("reduction", ["frictionless", "tangential_restitution_minus_one"])
def test_newton_restitution_special_cases(contacts, reduction):
    if reduction == "frictionless":
        contacts.friction[:] = 0.0
    else:
        contacts.tangential_restitution[:] = -1.0
    plastic, _, _ = reference_impulses(contacts)
    newton = (1.0 + contacts.restitution)[:, None] * plastic
    error = np.linalg.norm(contacts.impulse() - newton, axis=1)
    assert np.all(error <= RTOL * np.linalg.norm(newton, axis=1))


def test_elastic_impacts_inside_the_cone_keep_energy(contacts):
    contacts.restitution[:] = 1.0
    contacts.tangential_restitution[:] = 1.0
    _, _, candidate = reference_impulses(contacts)
    n = contacts.normal
    # A margin keeps rounding at the cone's surface from choosing the branch.
    inside = tangential_norm(n, candidate) <= (1.0 - 1e-6) * contacts.friction * dot(n, candidate)
    assert np.count_nonzero(inside) > 1000
    velocity, angular_velocity, _ = contacts.after(contacts.impulse())
    before = contacts.kinetic_energy(contacts.velocity, contacts.angular_velocity)[inside]
    after = contacts.kinetic_energy(velocity, angular_velocity)[inside]
    assert np.all(np.abs(after - before) <= RTOL * before)


def test_local_inverse_mass_is_the_velocity_change_per_unit_impulse(contacts):
    inverse_mass = local_inverse_mass(contacts.offset, contacts.mass, contacts.inertia)
    assert inverse_mass.shape == (BATCH, 2, 2)
    assert np.array_equal(inverse_mass, np.swapaxes(inverse_mass, 1, 2))
    assert np.all(np.linalg.eigvalsh(inverse_mass) > 0.0)
    impulse = np.random.default_rng(7).normal(0.0, 1e-3, (BATCH, 2))
    _, _, after = contacts.after(impulse)
    change = after - contacts.relative_velocity
    expected = np.einsum("nij,nj->ni", inverse_mass, impulse)
    assert np.allclose(change, expected, rtol=0.0, atol=RTOL * contacts.velocity_scale().max())


def test_apply_impulse_conserves_momentum(contacts):
    impulse = np.random.default_rng(8).normal(0.0, 1e-3, (BATCH, 2))
    position = np.random.default_rng(9).uniform(-5.0, 8.0, (BATCH, 2))  # centre of mass [m]
    velocity, angular_velocity, _ = contacts.after(impulse)
    m, inertia = contacts.mass, contacts.inertia
    assert np.allclose(m[:, None] * (velocity - contacts.velocity), impulse, rtol=1e-9, atol=0)
    spin_change = inertia * (angular_velocity - contacts.angular_velocity)
    torque = cross(contacts.offset, impulse)
    assert np.allclose(spin_change, torque, rtol=1e-9, atol=1e-18)

    # Angular momentum about the world origin changes by (contact point) x P.
    def angular_momentum(v, w):
        return m * cross(position, v) + inertia * w

    change = (angular_momentum(velocity, angular_velocity)
              - angular_momentum(contacts.velocity, contacts.angular_velocity))
    assert np.allclose(change, cross(position + contacts.offset, impulse), rtol=1e-8, atol=1e-15)


def test_scalar_coefficients_broadcast(contacts):
    scalar = impact_impulse(contacts.relative_velocity, contacts.normal, contacts.offset,
                            contacts.mass, contacts.inertia, 0.95, 0.75, 0.8)
    full = np.full(BATCH, 1.0)
    array = impact_impulse(contacts.relative_velocity, contacts.normal, contacts.offset,
                           contacts.mass, contacts.inertia, 0.95 * full, 0.75 * full, 0.8 * full)
    assert np.array_equal(scalar, array)


def test_literal_misprinted_cone_test_gains_energy():
    """Why Eq. (5) is corrected: as printed, this impact (found by random search) gains 21 %."""
    contacts = Contacts(
        relative_velocity=np.array([[2.256, 1.079]]),
        normal=np.array([[-0.99754523, 0.07002507]]),
        offset=np.array([[-0.0528, -0.0206]]),
        mass=np.array([1.906e-3]),
        inertia=np.array([2.569e-4]),
        restitution=np.array([0.979]),
        tangential_restitution=np.array([0.755]),
        friction=np.array([0.687]),
        velocity=np.array([[2.256, 1.079]]),
        angular_velocity=np.array([0.0]),
        surface_velocity=np.array([[0.0, 0.0]]),
    )
    before = contacts.kinetic_energy(contacts.velocity, contacts.angular_velocity)

    velocity, angular_velocity, _ = contacts.after(literal_misprint_impulse(contacts))
    assert contacts.kinetic_energy(velocity, angular_velocity) > 1.2 * before

    velocity, angular_velocity, _ = contacts.after(contacts.impulse())
    assert contacts.kinetic_energy(velocity, angular_velocity) <= before


def test_literal_misprint_breaks_energy_often_and_correction_never():
    contacts = random_contacts(seed=3)
    before = contacts.kinetic_energy(contacts.velocity, contacts.angular_velocity)
    with np.errstate(divide="ignore", invalid="ignore"):
        literal = literal_misprint_impulse(contacts)
    usable = np.all(np.isfinite(literal), axis=1)
    velocity, angular_velocity, _ = contacts.after(np.where(usable[:, None], literal, 0.0))
    gained = contacts.kinetic_energy(velocity, angular_velocity) > before * (1.0 + 1e-6)
    assert np.count_nonzero(gained & usable) > 0.001 * BATCH

    velocity, angular_velocity, _ = contacts.after(contacts.impulse())
    assert np.all(contacts.kinetic_energy(velocity, angular_velocity) <= before * (1.0 + RTOL))


# Analytic cases: the uniform disk of the world, r = 0.5 m, m = 2 g, I = m r^2 / 2, resting on a
# floor y = 0 (n = +y), so the contact point is straight below the centre and K = diag(3/m, 1/m).
DISK_RADIUS = 0.5
DISK_MASS = 0.002
DISK_INERTIA = 0.5 * DISK_MASS * DISK_RADIUS**2
COEFFICIENTS = [(0.95, 0.75), (0.0, 0.0), (1.0, 1.0), (0.5, -0.3), (0.3, -1.0)]


def disk_on_floor(velocity, angular_velocity, restitution, tangential_restitution, friction):
    count = len(velocity)
    offset = np.tile([0.0, -DISK_RADIUS], (count, 1))
    normal = np.tile([0.0, 1.0], (count, 1))
    surface = np.zeros((count, 2))
    relative = contact_velocity(velocity, angular_velocity, offset, surface)
    impulse = impact_impulse(relative, normal, offset, DISK_MASS, DISK_INERTIA, restitution,
                             tangential_restitution, friction)
    new_velocity, new_angular_velocity = apply_impulse(velocity, angular_velocity, impulse,
                                                       offset, DISK_MASS, DISK_INERTIA)
    new_relative = contact_velocity(new_velocity, new_angular_velocity, offset, surface)
    return impulse, new_velocity, new_angular_velocity, relative, new_relative


@pytest.mark.parametrize("restitution, tangential_restitution", COEFFICIENTS)
@pytest.mark.parametrize("friction", [0.0, 0.8, 100.0])
def test_disk_dropped_flat_bounces_without_spin(restitution, tangential_restitution, friction):
    velocity = np.array([[0.0, -2.0], [0.0, -0.01]])
    with np.errstate(all="raise"):
        impulse, new_velocity, new_spin, _, _ = disk_on_floor(
            velocity, np.zeros(2), restitution, tangential_restitution, friction)
    assert np.allclose(impulse[:, 0], 0.0, rtol=0, atol=1e-18)
    assert np.allclose(new_velocity[:, 0], 0.0, rtol=0, atol=1e-15)
    assert np.allclose(new_velocity[:, 1], -restitution * velocity[:, 1], rtol=1e-12, atol=1e-15)
    assert np.allclose(new_spin, 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("restitution, tangential_restitution", COEFFICIENTS)
def test_disk_on_frictionless_floor_keeps_tangential_velocity_and_spin(restitution,
                                                                         tangential_restitution):
    velocity = np.array([[1.5, -2.0], [-0.4, -0.3], [0.0, -1.0]])
    spin = np.array([3.0, -1.0, 2.0])
    _, new_velocity, new_spin, _, _ = disk_on_floor(velocity, spin, restitution,
                                                    tangential_restitution, 0.0)
    assert np.allclose(new_velocity[:, 0], velocity[:, 0], rtol=1e-12, atol=0)
    assert np.allclose(new_spin, spin, rtol=1e-12, atol=0)
    assert np.allclose(new_velocity[:, 1], -restitution * velocity[:, 1], rtol=1e-12, atol=0)


@pytest.mark.parametrize("restitution, tangential_restitution", COEFFICIENTS)
def test_sticking_disk_reverses_contact_slip_by_tangential_restitution(restitution,
                                                                         tangential_restitution):
    velocity = np.array([[1.5, -2.0], [-0.4, -0.3], [0.0, -1.0]])
    spin = np.array([3.0, -1.0, 2.0])
    impulse, _, _, before, after = disk_on_floor(velocity, spin, restitution,
                                                 tangential_restitution, 100.0)
    assert np.allclose(after[:, 0], -tangential_restitution * before[:, 0], rtol=1e-12,
                       atol=1e-15)
    assert np.allclose(after[:, 1], -restitution * before[:, 1], rtol=1e-12, atol=1e-15)
    # Along the floor the disk's contact point responds with K_tt = 1/m + r^2/I = 3/m.
    expected = -(1.0 + tangential_restitution) * before[:, 0] * DISK_MASS / 3.0
    assert np.allclose(impulse[:, 0], expected, rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("restitution, tangential_restitution", COEFFICIENTS[:4])
@pytest.mark.parametrize("friction", [0.05, 0.2])
def test_sliding_disk_takes_coulomb_friction(restitution, tangential_restitution, friction):
    if restitution == 0.0 and tangential_restitution == 0.0:
        restitution = 0.2  # a plastic impact's normal impulse alone; any e shows the law
    velocity = np.array([[3.0, -1.0], [-2.5, -0.5]])
    spin = np.array([1.0, -2.0])
    impulse, _, _, before, _ = disk_on_floor(velocity, spin, restitution, tangential_restitution,
                                             friction)
    normal_impulse = (1.0 + restitution) * DISK_MASS * -before[:, 1]
    assert np.allclose(impulse[:, 1], normal_impulse, rtol=1e-12, atol=0)
    expected = -friction * normal_impulse * np.sign(before[:, 0])
    assert np.allclose(impulse[:, 0], expected, rtol=1e-12, atol=0)


def test_impulse_noise_statistics():
    draws = impulse_noise(200_000, 1e-4, np.random.default_rng(4))
    assert draws.shape == (200_000, 2)
    assert np.all(np.abs(draws.mean(axis=0)) < 5 * 1e-4 / np.sqrt(200_000))
    assert np.allclose(draws.std(axis=0), 1e-4, rtol=0.01)
    assert abs(np.corrcoef(draws.T)[0, 1]) < 0.01
    again = impulse_noise(200_000, 1e-4, np.random.default_rng(4))
    assert np.array_equal(draws, again)


def test_impulse_noise_off_draws_nothing():
    rng = np.random.default_rng(5)
    zeros = impulse_noise(10, 0.0, rng)
    assert np.array_equal(zeros, np.zeros((10, 2)))
    assert rng.random() == np.random.default_rng(5).random()


def test_impulse_noise_rejects_negative_stddev():
    with pytest.raises(PlanarBattingError, match="stddev"):
        impulse_noise(3, -1e-4, np.random.default_rng(6))
