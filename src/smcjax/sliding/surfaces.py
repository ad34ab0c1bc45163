"""Sliding surfaces in the error e = y_d - y (3.5), e' its rate and I = int_0^t e."""


def linear_surface(e, de, lam):
    """s = e' + lambda e, the n = 2 case of (2.6)-(2.7)."""
    return de + lam * e


def pid_surface(e, de, integral, Kp, Ki, Kd):
    """s = Kp e + Kd e' + Ki int e (3.6)."""
    return Kp * e + Kd * de + Ki * integral


def pi_surface(e, integral, Kp, Ki):
    """s = Kp e + Ki int e (4.1)."""
    return Kp * e + Ki * integral


def pd_surface(e, de, Kp, Kd=1.0):
    """s = Kp e + Kd e' (4.7 with Kd = 1 in the thesis)."""
    return Kp * e + Kd * de
