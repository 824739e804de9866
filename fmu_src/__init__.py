"""fmu_src"""
