"""What every key of a scenario file means, with an example: the text of docs/scenario.md and
of the JSON Schema's ``description`` (an editor shows it), written once.

:data:`KEY_DOCS` maps a key's dotted path to (meaning, example). A table of named entries
has ``NAME`` in its path (``topology.graphs.NAME.edges``); the entries of an array of tables
have none (``network.links.src`` is the ``src`` of each ``[[network.links]]``). The
parameters of the shipped laws and delay and loss models are in :data:`PARAM_DOCS`, keyed by
(kind, model, parameter). ``tests/test_docs.py`` fails when a field of the schema or of a
shipped ``Params`` has no entry here, or an entry names no field. Times are in seconds.

Imports: nothing of fwat_des.
"""

from __future__ import annotations

#: dotted path → (meaning, an example as written in the key's table)
KEY_DOCS: dict[str, tuple[str, str]] = {
    # top level
    "name": ("A name for the scenario, shown in reports and figure titles.", 'name = "ring-8"'),
    "seed": (
        "Base seed of every random draw of the run (initial states, offsets, jitter, noise, "
        "generated graphs, each link's delays and losses). Each draw has its own stream keyed "
        "by what it is for, so changing one part leaves the others' draws unchanged.",
        "seed = 7",
    ),
    "plugins": (
        "Modules or .py files imported before the rest of the file is read, so that the laws "
        "and delay or loss models they register can be named here. A file is relative to the "
        "scenario file.",
        'plugins = ["my_laws.py"]',
    ),
    "provenance": (
        "Where the scenario came from (written by fwat-des into a run's resolved scenario.toml: "
        "source file, overrides, version). A table of strings; not read by the simulation.",
        'provenance = { source = "scenarios/paper_example1.toml" }',
    ),
    # [time]
    "time.t0": (
        "Start of the run: the initial states hold at t0 and the sampling clocks start there.",
        "t0 = 0.0",
    ),
    "time.tf": (
        "The prescribed time: a prescribed-time law's gain is η/(tf − t) and its input 0 from "
        "tf on; the metrics *_at_tf are read at tf. Must be > t0.",
        "tf = 4.0",
    ),
    "time.end": (
        "End of the simulation (default: tf). Set it beyond tf to see what happens after the "
        "prescribed time.",
        "end = 4.5",
    ),
    # [agents]
    "agents.n": ("Number of agents, numbered 0 … n − 1.", "n = 4"),
    "agents.dynamics": (
        "'single': ẋ_i = u_i; 'double': ẍ_i = u_i (position x, velocity v); 'unicycle': "
        "wheeled robots driven through a hand point ahead of the body, which moves as a double "
        "integrator in the plane. 'double' and 'unicycle' need a second-order law "
        "(fwat-double).",
        'dynamics = "single"',
    ),
    "agents.x0": (
        "Initial states (single and double integrators; required there): a list of n numbers, "
        "{uniform = [low, high]} or {normal = [mean, std]}, each agent drawn from its own "
        "stream.",
        "x0 = { uniform = [0.0, 1.0] }",
    ),
    "agents.v0": (
        "Initial velocities (double integrators) or speeds (unicycles): as x0; default 0.",
        "v0 = [0.0, 0.0, 0.0, 0.0]",
    ),
    "agents.position0": (
        "Initial body positions of unicycles (required there): a list of n [x, y] pairs, or "
        "a distribution as for x0 (each coordinate drawn).",
        "position0 = { uniform = [-1.0, 1.0] }",
    ),
    "agents.heading0": (
        "Initial headings of unicycles in radians, n numbers (required for unicycles).",
        "heading0 = [0.0, 1.57, 3.14, -1.57]",
    ),
    "agents.hand_length": (
        "Unicycles: distance from the body centre to the hand point that is controlled.",
        "hand_length = 0.1",
    ),
    "agents.omega0": (
        "Initial turn rates of unicycles in rad/s, n numbers; default 0.",
        "omega0 = [0.0, 0.0, 0.0, 0.0]",
    ),
    "agents.offsets": (
        "Formation targets x*_i: the agents agree on x − x* instead of x (double: n numbers; "
        "unicycle: n [x, y] pairs for the hand points). Default: plain consensus.",
        "offsets = [0.0, 1.0, 2.0, 3.0]",
    ),
    # [protocol]
    "protocol.law": (
        "The control law: a shipped one (below) or one a plug-in registers. Its parameters "
        "are further keys of [protocol] (a table may also hold other laws' parameters, e.g. "
        "for a study that sweeps the law).",
        'law = "fwat"',
    ),
    "protocol.guard.gain_cap": (
        "Caps the gain: g(t) = min(c/(tf − t), gain_cap) (c = eta for fwat). The sampled law "
        "stays stable up to tf when gain_cap·h·λmax² ≤ 2 (fwat-des check prints the limit). "
        "Default: no cap.",
        "gain_cap = 15.0",
    ),
    "protocol.guard.freeze_before": (
        "Sets the input to 0 from tf − freeze_before on, where the sampled law is unstable. "
        "Default: never.",
        "freeze_before = 0.01",
    ),
    "protocol.guard.input_limit": (
        "Clips every input to [−input_limit, input_limit] (also saturates an input that "
        "overflows to ±inf). Default: no limit.",
        "input_limit = 10.0",
    ),
    # [sampling]
    "sampling.period": (
        "Sampling period h: each agent samples, computes and holds its input every h seconds.",
        "period = 1e-3",
    ),
    "sampling.offsets": (
        "When each agent's clock starts within the first period: 'zero' (all sample together, "
        "at t0 + k·h), 'random' (agent i at t0 + o_i + k·h with o_i drawn uniformly in [0, h) "
        "from its own stream) or a list of n offsets, each in [0, h).",
        'offsets = "random"',
    ),
    "sampling.jitter": (
        "Each sample instant is moved by an independent draw uniform in [−jitter, +jitter] "
        "(kept in [t0, end] and increasing); must be < h/2. Default 0: exact clocks.",
        "jitter = 1e-4",
    ),
    # [sensing]
    "sensing.mode": (
        "How an agent learns its neighbours' states: 'local' (it measures x_j − x_i exactly "
        "at its sample instant, without the network; fwat still sends its s_i over it) or "
        "'messages' (from the state x_j each "
        "neighbour last sent, which arrived strictly before now: delays and losses apply; a "
        "zero delay is one sample).",
        'mode = "messages"',
    ),
    "sensing.noise": (
        "Standard deviation of Gaussian noise added to each sensed relative state x_j − x_i "
        "(each agent its own stream). Default 0.",
        "noise = 0.01",
    ),
    "sensing.self": (
        "With mode = 'messages', single integrators: which own state a neighbour's delayed "
        "state is compared with — 'current' (x_j(t − τ) − x_i(t), also when not set) or "
        "'as_sent' (x_j(t − τ) − x_i(t − τ), both at the message's send time: the classical "
        "ẋ = −kL x(t − τ); run by the agents engine).",
        'self = "as_sent"',
    ),
    # [topology]
    "topology.graphs.NAME.edges": (
        "A graph given by its undirected edges [i, j] (agents 0 … n − 1, no self loops, no "
        "duplicates).",
        "G1 = { edges = [[0, 1], [1, 2], [2, 3]] }",
    ),
    "topology.graphs.NAME.generator": (
        "A generated graph on the n agents: 'cycle', 'path', 'complete', 'star' (centre 0), "
        "'random_regular' (needs d), 'erdos_renyi' (needs p), 'random_geometric' (needs "
        "radius; points in the unit square).",
        'ring = { generator = "cycle" }',
    ),
    "topology.graphs.NAME.seed": (
        "Seed of a random generator (random_regular, erdos_renyi, random_geometric). Default: "
        "drawn from the scenario's seed and the graph's name.",
        'R = { generator = "random_regular", d = 6, seed = 3 }',
    ),
    "topology.graphs.NAME.d": (
        "Degree of every agent of a random_regular graph (n·d even, d < n).",
        'R = { generator = "random_regular", d = 6 }',
    ),
    "topology.graphs.NAME.p": (
        "Probability of each edge of an erdos_renyi graph.",
        'ER = { generator = "erdos_renyi", p = 0.3 }',
    ),
    "topology.graphs.NAME.radius": (
        "Connection radius of a random_geometric graph (agents closer than it are neighbours).",
        'RG = { generator = "random_geometric", radius = 0.3 }',
    ),
    "topology.cycle.period": (
        "A periodic schedule: the graph switches every period seconds, from t0 on, in the "
        "order given (exactly one of cycle and schedule).",
        'cycle = { period = 0.5, order = ["G1", "G2", "G3"] }',
    ),
    "topology.cycle.order": (
        "The graphs of a periodic schedule, by name, in the order they are used (repeated).",
        'cycle = { period = 0.5, order = ["G1", "G2"] }',
    ),
    "topology.schedule": (
        "A piecewise-constant schedule: [start, graph name] steps, the first at t0, starts "
        "increasing; each graph holds until the next start (exactly one of cycle and "
        "schedule).",
        'schedule = [[0.0, "G1"], [2.0, "G2"]]',
    ),
    "topology.empty_intervals": (
        "Half-open intervals [start, end) in which the graph has no edges, whatever the "
        "schedule (no agent senses or hears anyone).",
        "empty_intervals = [[1.0, 1.5]]",
    ),
    # [network]
    "network.delay": (
        "The delay model of every directed link: {model = NAME, ...its parameters} (below). "
        "Default: constant 0. A message sent at t arrives at t + delay.",
        'delay = { model = "uniform", low = 0.0, high = 0.005 }',
    ),
    "network.loss": (
        "The loss model of every directed link: {model = NAME, ...its parameters} (below). "
        "Default: none.",
        'loss = { model = "bernoulli", p = 0.1 }',
    ),
    "network.on_link_removed": (
        "What happens to messages in flight on a link whose edge disappears (a switch or an "
        "empty interval): 'drop' (they are lost, logged link_down) or 'deliver' (they still "
        "arrive). Either way the receiver forgets the message it held from that neighbour.",
        'on_link_removed = "deliver"',
    ),
    "network.max_age": (
        "A received message older than max_age seconds (by its send time) is no longer used: "
        "the neighbour counts as not heard from. Default inf: the latest message is used "
        "however old.",
        "max_age = 0.05",
    ),
    "network.links.src": (
        "[[network.links]]: a per-link override; src is the sending agent of the directed "
        "link it changes.",
        "src = 0",
    ),
    "network.links.dst": ("The receiving agent of the overridden link (≠ src).", "dst = 1"),
    "network.links.delay": (
        "This link's own delay model, as network.delay (default: network.delay).",
        'delay = { model = "constant", value = 0.02 }',
    ),
    "network.links.loss": (
        "This link's own loss model, as network.loss (default: network.loss).",
        'loss = { model = "bernoulli", p = 0.5 }',
    ),
    "network.links.outages": (
        "This link's own outages, besides network.outages: [start, end) intervals in which "
        "every message it sends is lost.",
        "outages = [[1.0, 1.2]]",
    ),
    "network.outages": (
        "Half-open intervals [start, end) in which every message sent on any link is lost (a "
        "loss burst with p = 1); the links' delay and loss draws go on as usual meanwhile.",
        "outages = [[2.0, 2.1]]",
    ),
    # [log]
    "log.every": (
        "A row of the states table every `every` sampling periods from t0 (plus rows at tf and "
        "end). Only what is recorded changes, not the run.",
        "every = 10",
    ),
    "log.messages": (
        "Record every message as a row of the messages table (false: only the counts in the "
        "metrics; saves memory on large runs).",
        "messages = false",
    ),
    "log.settle_tol": (
        "settling_time is the first logged t after which the disagreement stays ≤ "
        "settle_tol · its value at t0.",
        "settle_tol = 1e-3",
    ),
    "log.blowup": (
        "A state (position) beyond ±blowup, or a non-finite input, ends the run as diverged.",
        "blowup = 1e12",
    ),
}

#: (kind, model or law, parameter) → meaning, for the shipped laws and models
PARAM_DOCS: dict[tuple[str, str, str], str] = {
    ("law", "fwat", "eta"): "η: the gain is η/(tf − t); above 1/λ̄2² for consensus at tf.",
    ("law", "pal", "eta"): "η: the gain is η/(tf − t).",
    ("law", "pt-linear", "kappa"): "κ: the gain is κ/(tf − t).",
    ("law", "linear", "k"): "Constant gain k.",
    ("law", "finite-time", "k"): "Gain k.",
    ("law", "finite-time", "alpha"): "Exponent α of sig(x_j − x_i)^α, 0 < α < 1.",
    ("law", "fixed-time", "a"): "Gain a of the sig(·)^μ term.",
    ("law", "fixed-time", "b"): "Gain b of the sig(·)^ν term.",
    ("law", "fixed-time", "mu"): "Exponent μ, 0 < μ < 1.",
    ("law", "fixed-time", "nu"): "Exponent ν > 1.",
    ("law", "fwat-double", "eta"): "η: the coupling gain η/(tf − t).",
    ("law", "fwat-double", "eta2"): "η2: the velocity-tracking gain η2/(t1 − t), until t1.",
    ("law", "fwat-double", "t1"): "The time the velocity tracking ends, t0 < t1 < tf.",
    ("delay", "constant", "value"): "The delay of every message.",
    ("delay", "uniform", "low"): "Smallest delay (≤ high).",
    ("delay", "uniform", "high"): "Largest delay: uniform in [low, high].",
    ("delay", "exponential", "mean"): "Mean of the exponential part.",
    ("delay", "exponential", "offset"): "A fixed delay added to each draw.",
    ("delay", "lognormal", "median"): "Median of the lognormal part (e^μ).",
    ("delay", "lognormal", "sigma"): "σ of the underlying normal.",
    ("delay", "lognormal", "offset"): "A fixed delay added to each draw.",
    ("delay", "scipy", "dist"): "Name of a continuous distribution of scipy.stats (gamma, ...).",
    ("delay", "scipy", "loc"): "Shift, as scipy's loc (seconds).",
    ("delay", "scipy", "scale"): "Stretch, as scipy's scale (seconds).",
    ("delay", "trace", "path"): "CSV or Parquet file, relative to the scenario file.",
    ("delay", "trace", "column"): "Column of delays in seconds (≥ 0); row k: the k-th message.",
    ("delay", "trace", "at_end"): "After the last row: 'loop' (start again) or 'hold' (keep it).",
    ("loss", "bernoulli", "p"): "Probability that each message is lost, independently.",
    ("loss", "gilbert_elliott", "p_gb"): "Probability of moving good → bad after a message.",
    ("loss", "gilbert_elliott", "p_bg"): "Probability of moving bad → good after a message.",
    ("loss", "gilbert_elliott", "loss_good"): "Probability of a loss in the good state.",
    ("loss", "gilbert_elliott", "loss_bad"): "Probability of a loss in the bad state.",
    ("loss", "trace", "path"): "CSV or Parquet file, relative to the scenario file.",
    ("loss", "trace", "column"): "Column of losses (true/false or 1/0); row k: the k-th message.",
    ("loss", "trace", "at_end"): "After the last row: 'loop' (start again) or 'hold' (keep it).",
}

#: what each shipped model does, by (kind, name)
MODEL_DOCS: dict[tuple[str, str], str] = {
    ("delay", "constant"): "Every message has the same delay.",
    ("delay", "uniform"): "Delays uniform in [low, high].",
    ("delay", "exponential"): "offset + an exponential draw of the given mean.",
    ("delay", "lognormal"): "offset + a lognormal draw (median, sigma).",
    ("delay", "scipy"): (
        "A draw from any continuous distribution of scipy.stats: dist, loc, scale and its "
        "shape parameters by scipy's names (further keys: a for gamma, b for pareto, ...); "
        "its support must not reach below 0."
    ),
    ("delay", "trace"): (
        "Replays a measured trace, row k for the k-th message of a link; with src and dst "
        "columns each directed link replays its own rows."
    ),
    ("loss", "none"): "No message is lost.",
    ("loss", "bernoulli"): "Each message is lost with probability p, independently.",
    ("loss", "gilbert_elliott"): (
        "Two-state Markov loss (bursts): lost with loss_good or loss_bad in the current state, "
        "then the state flips with p_gb or p_bg; the first state is drawn from the stationary "
        "distribution, P(bad) = p_gb/(p_gb + p_bg)."
    ),
    ("loss", "trace"): "Replays a measured trace of losses, as the trace delay model.",
}
