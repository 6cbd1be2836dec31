"""PNG figures of a run: the paper's simulation figures (Figs. 4-23) and the flight-log set.

matplotlib is optional (``pip install 'fcstack[plots]'``) and imported only when a figure is drawn,
so the rest of the package runs without it. Figures are drawn on ``matplotlib.figure.Figure`` objects
with the Agg backend, never through pyplot's global state, so plotting from a worker thread or a
headless box is safe and nothing is left open afterwards.

Display conventions: angles in degrees, rates in rad/s, positions in NED metres; the 3-D path is drawn
east-north-up so the picture is not mirrored. q and -q are one attitude, so the commanded quaternion
is drawn continuous in time and the true one in the commanded one's hemisphere; Euler angles of the
true attitude take, of the two equivalent ZYX triples, the one nearest the command (the branch that
stays readable through 90 deg pitch).
"""

from fcstack.plots.cases import plot_case, plot_case_a, plot_case_b, plot_case_c
from fcstack.plots.data import PlotError, euler_near, euler_zyx
from fcstack.plots.flight import plot_flight, summary_png

__all__ = ["PlotError", "euler_near", "euler_zyx", "plot_case", "plot_case_a", "plot_case_b", "plot_case_c",
           "plot_flight", "summary_png"]
