"""Independent validation tools (no code shared with the indirect solver).

`validation.direct_method` is a direct-method (parameterised-control, SLSQP) reference for the
fuel-optimal finite-thrust deorbit problem; it imports only constants and cases.
"""
