"""The SAVi paper's published numbers as data, each table with where the paper prints it.

The paper is Chen, Al-Halah and Grauman, "Semantic Audio-Visual Navigation", CVPR 2021, with its
supplementary material. Its numbers were measured on SoundSpaces' Matterport3D scans with 300M training
steps per agent; savibench's homes, sounds and budgets differ, so what ``savibench report`` sets beside
them is the findings (orderings, gaps, ablation directions), never an expectation that absolute numbers
match. Navigation rows hold Success, SPL, SNA, DTG and SWS in :data:`savibench.metrics.METRICS` order:
percentages, DTG in metres.

Example::

    from savibench.paper import TABLE1_UNHEARD
    TABLE1_UNHEARD.rows["SAVi"]          # (24.8, 17.2, 13.2, 9.9, 14.7)
"""

from __future__ import annotations

from dataclasses import dataclass

CITATION = "Chen, Al-Halah and Grauman, Semantic Audio-Visual Navigation, CVPR 2021"


@dataclass(frozen=True)
class PaperTable:
    """One table of the paper: rows of numbers by method, and where the paper prints them."""

    title: str
    source: str
    """Where in the paper: table number and caption, or the sentence the numbers come from."""
    columns: tuple[str, ...]
    rows: dict[str, tuple[float | None, ...]]
    """Method name as the paper writes it -> one number per column (None: the paper gives none)."""


NAVIGATION_COLUMNS = ("Success", "SPL", "SNA", "DTG", "SWS")

TABLE1_HEARD = PaperTable(
    title="Table 1, heard sounds",
    source="main paper, Table 1 ('Navigation performance on the SoundSpaces Matterport3D dataset'), "
           "Heard Sounds columns",
    columns=NAVIGATION_COLUMNS,
    rows={
        "Random": (1.4, 3.5, 1.2, 17.0, 1.4),
        "ObjectGoal RL": (1.5, 0.8, 0.6, 16.7, 1.1),
        "Gan et al.": (29.3, 23.7, 23.0, 11.3, 14.4),
        "Chen et al.": (21.6, 15.1, 12.1, 11.2, 10.7),
        "AV-WaN": (20.9, 16.8, 16.2, 10.3, 8.3),
        "SMT+Audio": (22.0, 16.8, 16.0, 12.4, 8.7),
        "SAVi": (33.9, 24.0, 18.3, 8.8, 21.5),
    },
)

TABLE1_UNHEARD = PaperTable(
    title="Table 1, unheard sounds",
    source="main paper, Table 1 ('Navigation performance on the SoundSpaces Matterport3D dataset'), "
           "Unheard Sounds columns",
    columns=NAVIGATION_COLUMNS,
    rows={
        "Random": (1.4, 3.5, 1.2, 17.0, 1.4),
        "ObjectGoal RL": (1.5, 0.8, 0.6, 16.7, 1.1),
        "Gan et al.": (15.9, 12.3, 11.6, 12.7, 8.0),
        "Chen et al.": (18.0, 13.4, 12.9, 12.9, 6.9),
        "AV-WaN": (17.2, 13.2, 12.7, 11.0, 6.9),
        "SMT+Audio": (16.7, 11.9, 10.0, 12.1, 8.5),
        "SAVi": (24.8, 17.2, 13.2, 9.9, 14.7),
    },
)

TABLE2_DISTRACTOR = PaperTable(
    title="Table 2, unheard sounds with unheard distractor sounds",
    source="main paper, Table 2 ('Navigation performance on unheard sounds in the presence of unheard "
           "distractor sounds')",
    columns=NAVIGATION_COLUMNS,
    rows={
        "Chen et al.": (4.0, 2.4, 2.0, 14.7, 2.3),
        "AV-WaN": (3.0, 2.0, 1.8, 14.0, 1.6),
        "SMT+Audio": (4.2, 2.9, 2.1, 14.9, 2.8),
        "SAVi": (11.8, 7.4, 5.0, 13.1, 8.4),
    },
)

TABLE3_ABLATIONS = PaperTable(
    title="Table 3, SAVi's ablations (unheard sounds)",
    source="main paper, Table 3 ('Ablation experiment results'); the GRU row is the supplementary table "
           "'Ablation of our policy network with a typical RNN+MLP' (SAVi w/ RNN+MLP)",
    columns=NAVIGATION_COLUMNS,
    rows={
        "Full model": (24.8, 17.2, 13.2, 9.9, 14.7),
        "C_t-only": (20.5, 13.5, 11.6, 9.8, 11.0),
        "L_t-only": (23.9, 16.2, 13.5, 9.3, 13.8),
        "w/o aggregation": (21.9, 14.3, 11.1, 9.7, 13.4),
        "SAVi w/ RNN+MLP": (21.4, 15.4, 12.6, 9.8, 11.2),
    },
)

DESCRIPTOR_ACCURACY = PaperTable(
    title="goal descriptor accuracy (unheard sounds)",
    source="main paper, section 'Goal descriptor accuracy and aggregation': 'The average location prediction "
           "error is 8.1 m and the average category prediction accuracy is 64.5 % with aggregation, and 8.4 m, "
           "53.6 % without aggregation'",
    columns=("location error (m)", "category accuracy (%)"),
    rows={"without aggregation": (8.4, 53.6), "with aggregation": (8.1, 64.5)},
)

DISTRACTOR_MATRIX = PaperTable(
    title="success rate of goals (rows) with each distractor type (columns), SAVi",
    source="supplementary, 'Analysis of Semantic Audio-Visual Navigation with Distractors', table 'Success "
           "rate of goals (rows) in the presence of various distractors (columns)'; a fraction per goal type",
    columns=("Beeps", "Music", "Creak", "Horn", "Telephone"),
    rows={
        "Chair": (0.26, 0.28, 0.20, 0.20, 0.24),
        "Cabinet": (0.25, 0.25, 0.14, 0.12, 0.23),
        "Counter": (0.28, 0.47, 0.34, 0.25, 0.41),
        "Sink": (0.03, 0.07, 0.03, 0.0, 0.07),
        "TV": (0.14, 0.19, 0.19, 0.14, 0.19),
    },
)

PAPER_DIFFERENCES = {
    "off-policy": ("4.8 Success and 4.7 SPL below the full model",
                   "supplementary, 'On-policy Location Predictor Training': an off-policy (Gan-style) location "
                   "predictor underperforms SAVi by 4.8 % Success and 4.7 % SPL on unheard sounds"),
    "random-category": ("Success and SPL up to 8 below the full model",
                        "main paper, 'Analyzing the goal descriptor': injecting a random category label instead of "
                        "C_t at the episode's start drops Success and SPL by up to 8 %"),
    "oracle-descriptor": ("65 SPL on heard sounds, against 24 with predicted descriptors",
                          "supplementary, 'Ablation with True Goal Category and Location': 65 % SPL 'compared to the "
                          "24 % SPL under the same setting but with predicted descriptors'; 24.0 is SAVi's heard SPL "
                          "in Table 1 (unheard: 17.2), so the setting is heard sounds"),
}
"""Ablations the paper reports only as a difference to the full model: (the difference, where it says so)."""

ORACLE_DESCRIPTOR_HEARD_SPL = 65.0
"""SAVi's SPL given the true goal category and location, on heard sounds (PAPER_DIFFERENCES['oracle-descriptor'])."""
