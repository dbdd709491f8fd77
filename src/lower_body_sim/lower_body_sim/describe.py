"""The sim's start-up line: what runs, and which paths (docs/accelerators.md)."""
from __future__ import annotations


def body_note(physics, base: str, links: str) -> str:
    """The ground or the flexible links, when the body has them."""
    if base != 'fixed':
        return (f'base {base} on the ground (mu={physics.friction:g}, standing '
                f'height {physics.standing_height_m:.4f} m), ')
    if links != 'flexible':
        return ''
    return (f'flexible links (zeta_s={physics.structural_damping_ratio:g}, '
            f'{physics.substeps} sub-steps, max omega*h={physics.omega_dt():.2f}), ')


def start_line(n_driven: int, clock_mode: str, dt_s: float, rotor: bool, body: str,
               gate_in_c: bool, in_receive_thread: bool, step_in_c: bool) -> str:
    where = ', in the receive thread' if in_receive_thread else ''
    return (f'sim: {n_driven} driven joint{"s" if n_driven != 1 else ""}, {clock_mode}, '
            f'dt={dt_s * 1e3:.1f} ms, rotor model {"on" if rotor else "off"}, {body}'
            f'effort commands in {"C" if gate_in_c else "Python"}{where}, step in '
            f'{"C" if step_in_c else "Python"}')
