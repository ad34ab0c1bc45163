"""The sensor: what the controller reads of the plant (``[sensor]``; docs/scenario.md).

The measured signals are display-state components (the scenario's ``x0`` coordinates: the
tank's level, the pendulum's angle). Each reading is

    y_m = Q(x_i + sigma_i xi),   Q(v) = q_i round(v / q_i)  (q_i = 0: no quantiser)

with xi standard normal, drawn once per sample (per step dt in continuous mode, held over
the step's stages) from the scenario's seed: the draw of sample k is
``normal(fold_in(key, k))``, a function of k alone, so that every particle of a swarm sees the
same realisation (common random numbers), a rollout run in pieces sees the one of the whole
run, and :func:`noise_realisation` exports it (the bridge replays it). ``delay`` whole
samples of transport delay hold the readings in a buffer: the controller reads at sample k
the reading taken at sample k - delay (the first reading until then).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp


class Sensor(eqx.Module):
    """The measured display-state components, their noise, quantisers and delay.

    Parameters
    ----------
    measured : tuple of int
        Display-state indices of the measured signals, in order.
    noise : tuple of float
        White Gaussian standard deviation per measured signal.
    quantisation : tuple of float
        Quantiser step per measured signal (0: none).
    delay : int
        Whole samples of transport delay.
    key : PRNG key (a uint32 pair), optional
        The noise realisation's key (:func:`noise_key`), data so that a batch of noise
        realisations is a vmap over it; None in a closed loop held as a static template
        (a tuning cost's, which brings its keys).
    """

    measured: tuple = eqx.field(static=True)
    noise: tuple = eqx.field(static=True)
    quantisation: tuple = eqx.field(static=True)
    delay: int = eqx.field(static=True, default=0)
    key: jax.Array | None = None

    @property
    def noisy(self) -> bool:
        return any(s > 0 for s in self.noise)

    def draw(self, k):
        """The standard-normal draw of sample (or step) k, one per measured signal."""
        if not self.noisy:
            return jnp.zeros((len(self.measured),))
        return jax.random.normal(jax.random.fold_in(self.key, k), (len(self.measured),))

    def read(self, x_display, xi):
        """The readings of the display state under the draw xi."""
        values = [x_display[i] for i in self.measured]
        out = []
        for value, sigma, q, w in zip(
            values, self.noise, self.quantisation, list(xi), strict=True
        ):
            reading = value + sigma * w if sigma > 0 else value
            if q > 0:
                reading = q * jnp.round(reading / q)
            out.append(reading)
        return jnp.stack(out)

    def init_buffer(self, first):
        """The delay line at t = 0, filled with the first reading ((delay, m); (0, m))."""
        return jnp.tile(first[None], (self.delay, 1))

    def delayed(self, buffer, reading):
        """``(reading_seen, buffer_after)``: the reading the controller uses now and the
        delay line with this sample's reading appended."""
        if self.delay == 0:
            return reading, buffer
        return buffer[0], jnp.concatenate([buffer[1:], reading[None]])


def noise_key(seed: int, realisation: int = 0):
    """The key of realisation ``realisation`` of seed ``seed``: simulate runs realisation 0,
    a tuning cost averages realisations 0 .. noise_seeds - 1."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), realisation)


def without_key(system):
    """The closed loop with its sensor's key removed (a hashable, static template)."""
    if system.sensor is None:
        return system
    return dataclasses.replace(system, sensor=dataclasses.replace(system.sensor, key=None))


def with_key(system, key):
    """The closed loop with its sensor's noise drawn from ``key``."""
    return dataclasses.replace(system, sensor=dataclasses.replace(system.sensor, key=key))


def noise_realisation(sensor: Sensor, samples: int):
    """The (samples, m) noise the sensor adds, sigma_i xi_(k, i), at samples k = 0 ..
    samples - 1 (before quantisation): what a replay of the rollout needs."""
    draws = jax.vmap(sensor.draw)(jnp.arange(samples))
    return draws * jnp.asarray(sensor.noise)
