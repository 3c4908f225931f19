"""TSR dynamics model (CasADi) and the plant node that owns simulated time"""
