"""What a run means: metrics, the paper's claims, reports with figures, Monte-Carlo studies.

Pure: numpy, matplotlib and the standard library.
"""
