"""4D world model side: reconstruction of RGB-DN clips into refined depth and 4D point clouds."""
