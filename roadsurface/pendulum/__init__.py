"""Pendulum: the inverted-pendulum friction study of thesis Sections 3.5 and 4.4.

Owns the cart-pole with motor and track friction (eqs. 3.18-3.27, Table 3.3),
its LQR, the 24 training data sets and the test set (normalised, noisy
theta / x / V windows labelled with the friction force), the study that
trains the shared LSTM and Nadaraya-Watson models on them (Tables 3.5, 4.3)
and its report. Data flows one way: dynamics -> datasets -> models -> report.
"""
