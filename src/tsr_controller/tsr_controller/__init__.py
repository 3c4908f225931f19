"""TSR tracking controller node and the SIL runner"""
