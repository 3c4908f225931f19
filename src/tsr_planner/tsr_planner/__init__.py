"""TSR minimum-fuel trajectory planner (CasADi collocation, IPOPT) and planner node"""
