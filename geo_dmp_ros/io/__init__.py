"""geo_dmp_ros.io"""
